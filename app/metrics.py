"""Prometheus metrics of this process (scraped at ``GET /metrics``)."""

from prometheus_client import Counter, Gauge, Histogram

PLAN_LATENCY = Histogram(
    "wmplan_plan_latency_seconds",
    "Plan job wall time (worker)",
    ["platform"],
    buckets=(1, 2, 5, 10, 20, 40, 80, 160, 320, 640),
)
PLANS_FINISHED = Counter("wmplan_plans_finished_total", "Plans finished by status", ["status"])
QUEUE_DEPTH = Gauge("wmplan_queue_depth", "Plan jobs waiting or running", ["status"])
REPLAN_DECISIONS = Counter("wmplan_replan_decisions_total", "Replan guard decisions", ["decision"])
REPLAN_LATENCY = Histogram(
    "wmplan_replan_latency_seconds",
    "Replan request wall time",
    buckets=(0.05, 0.1, 0.25, 0.5, 1, 2, 5, 10, 20),
)
LLM_FALLBACKS = Counter(
    "wmplan_llm_fallbacks_total", "Missions planned without a usable LLM skeleton", ["reason"]
)
