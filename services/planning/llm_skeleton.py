"""The LLM planning interface: one call per mission for an ordered macro skeleton.

The prompt gives the platform's macro vocabulary (with what each applies), the obstacle boxes,
the environment and an optional terrain summary; for the ASV it states the no-strafe rule. The
answer must match :data:`schema` (``{"steps": [{"macro", "duration"}]}``) and is validated:
non-JSON, unknown macros, sway on the ASV, negative or absurd durations are rejected with a
reason. Either way the outcome is recorded (model, prompt hash, raw answer, latency).
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable

from models.dynamics.macros import macro_set
from services.domain import MAX_STEP_S, Mission, Skeleton, Step
from services.llm.base import ChatLLM, LLMUnavailable
from services.llm.breaker import CircuitBreaker
from services.planning.planner import LLMOutcome

# Steps an LLM skeleton may have (the schema's maxItems; a skeleton is the macros' order, and
# the ten benchmark missions' best ones have 3-8 steps). It bounds every answer's length, so a
# model that lists macros until it is stopped ends its document instead of being cut off.
LLM_MAX_STEPS = 12


class SkeletonRejected(ValueError):  # noqa: N818
    pass


def schema(platform: str) -> dict:
    """The answer's JSON schema: the platform's macro names as an enum (the ASV's has no sway),
    1 to :data:`LLM_MAX_STEPS` steps of 1 to ``MAX_STEP_S`` whole seconds, no other keys.
    Servers that enforce a schema (Ollama's ``format``, OpenAI-style ``response_format``, the
    local backend's mask) cannot answer outside it; :func:`parse_skeleton` still checks every
    answer (and takes any duration in (0, ``MAX_STEP_S``] from servers that do not)."""
    macro = {"type": "string", "enum": list(macro_set(platform).names)}
    # whole seconds: the optimizer sets the real durations, and a decimal costs a small model
    # two more tokens a step
    duration = {"type": "integer", "minimum": 1, "maximum": int(MAX_STEP_S)}
    return {
        "type": "object",
        "properties": {
            "steps": {
                "type": "array",
                "minItems": 1,
                "maxItems": LLM_MAX_STEPS,
                "items": {
                    "type": "object",
                    "properties": {"macro": macro, "duration": duration},
                    "required": ["macro", "duration"],
                    "additionalProperties": False,
                },
            }
        },
        "required": ["steps"],
        "additionalProperties": False,
    }


def build_prompt(m: Mission, terrain_summary: str = "") -> tuple[str, str]:
    """System and user messages for mission ``m``."""
    ms = macro_set(m.platform)
    vocab = "\n".join(f"- {mc.name}: {mc.description}" for mc in ms.macros)
    vehicle = (
        "BlueROV2 Heavy AUV, 6-DOF, eight thrusters; NED frame, depth is +z"
        if m.platform == "auv"
        else "Blueboat ASV, 3-DOF, two differential thrusters"
    )
    rules = ""
    if m.platform == "asv":
        rules = (
            "\nThe Blueboat cannot move sideways (no sway macro exists: it has no lateral "
            "thrust). Reach lateral offsets with turn-forward-turn sequences."
        )
    system = (
        f"You plan missions for a {vehicle} working near offshore wind turbines. "
        f"Answer only with JSON: an ordered list of at most {LLM_MAX_STEPS} steps, each a "
        "macro from the vocabulary and a whole number of seconds. A world model refines the "
        f"durations later, so focus on the order of macros.\nMacros:\n{vocab}{rules}"
    )
    boxes = (
        "\n".join(
            f"- {b.label or 'obstacle'}: center {b.center} m, half extents {b.half} m"
            for b in m.boxes
        )
        or "- none"
    )
    env = m.environment
    user = (
        f"Start pose {m.start} (x, y{', z' if m.dim == 3 else ''}, angles in rad; heading 0 "
        f"= north = +x, positive = clockwise). Goal position {m.goal} m.\n"
        f"Obstacles (axis-aligned boxes, already inflated for safety):\n{boxes}\n"
        f"Environment: current {env.current_ned} m/s (NED, toward), wind {env.wind_speed} m/s"
        f" from {env.wind_from_deg} deg, significant wave height {env.wave_hs} m."
    )
    terrain_summary = terrain_summary or m.terrain_summary
    if terrain_summary:
        user += f"\nTerrain: {terrain_summary}"
    return system, user


def parse_skeleton(text: str, platform: str) -> Skeleton:
    """Validate an LLM answer; raises :class:`SkeletonRejected` with the reason."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SkeletonRejected(f"answer is not JSON: {exc.msg} at char {exc.pos}") from exc
    steps = doc.get("steps") if isinstance(doc, dict) else None
    if not isinstance(steps, list) or not steps:
        raise SkeletonRejected("answer has no non-empty 'steps' list")
    if len(steps) > LLM_MAX_STEPS:
        raise SkeletonRejected(f"{len(steps)} steps, more than the limit {LLM_MAX_STEPS}")
    ms = macro_set(platform)
    out = []
    for i, st in enumerate(steps):
        if not isinstance(st, dict) or "macro" not in st or "duration" not in st:
            raise SkeletonRejected(f"steps[{i}] needs 'macro' and 'duration'")
        mac, dur = st["macro"], st["duration"]
        if platform == "asv" and isinstance(mac, str) and mac.startswith("sway"):
            raise SkeletonRejected(f"steps[{i}]: {mac!r} is a sway, which the ASV cannot do")
        if mac not in ms:
            raise SkeletonRejected(f"steps[{i}]: unknown macro {mac!r}")
        if not isinstance(dur, int | float) or isinstance(dur, bool) or not 0 < dur <= MAX_STEP_S:
            raise SkeletonRejected(f"steps[{i}]: duration {dur!r} outside (0, {MAX_STEP_S}] s")
        out.append(Step(macro=mac, duration=float(dur)))
    return Skeleton(steps=out, source="llm")


def _who(client: ChatLLM) -> dict:
    return {"backend": client.backend, "model": client.model}


def llm_skeleton(m: Mission, client: ChatLLM, terrain_summary: str = "") -> LLMOutcome:
    """Ask the LLM once; never raises for LLM trouble (the outcome says what happened)."""
    system, user = build_prompt(m, terrain_summary)
    try:
        reply = client.chat_json(system, user, schema(m.platform))
    except LLMUnavailable as exc:
        return LLMOutcome("unavailable", None, {**_who(client), "reason": str(exc)})
    detail = {
        "backend": reply.backend,
        "model": reply.model,
        "prompt_hash": reply.prompt_hash,
        "raw": reply.content,
        "latency_s": reply.latency_s,
    }
    try:
        return LLMOutcome("ok", parse_skeleton(reply.content, m.platform), detail)
    except SkeletonRejected as exc:
        return LLMOutcome("rejected", None, {**detail, "reason": str(exc)})


def llm_skeleton_within(
    m: Mission,
    client: ChatLLM,
    deadline_s: float,
    breaker: CircuitBreaker,
    poll: Callable[[], None] = lambda: None,
    poll_s: float = 0.25,
) -> LLMOutcome:
    """:func:`llm_skeleton`, bounded: the answer within ``deadline_s`` or a ``timeout``
    outcome; ``skipped`` without a call while ``breaker`` is open. ``poll`` runs every
    ``poll_s`` while waiting and may raise to abandon the wait (a cancelled plan). The outcome's
    ``wait_s`` is the time spent here. Timeouts and unreachable servers count as breaker
    failures; any answer (even a rejected skeleton) as a success."""
    t0 = time.perf_counter()
    if not breaker.allow():
        st = breaker.status()
        return LLMOutcome(
            "skipped",
            None,
            {
                **_who(client),
                "wait_s": 0.0,
                "reason": f"the LLM failed {st['failures']} times in a row; not asked again for "
                f"{st.get('retry_in_s', 0)} s (circuit breaker open)",
            },
        )
    box: list[LLMOutcome] = []
    worker = threading.Thread(
        target=lambda: box.append(llm_skeleton(m, client)), name="wmplan-llm-call", daemon=True
    )
    worker.start()
    try:
        while worker.is_alive() and time.perf_counter() - t0 < deadline_s:
            worker.join(poll_s)
            poll()
    except BaseException:
        breaker.abandon()  # no verdict on the LLM
        raise
    wait = round(time.perf_counter() - t0, 3)
    if not box:  # the thread ends by itself: the client's own timeout is the deadline too
        breaker.record(False)
        reason = f"no answer within the plan's LLM deadline of {deadline_s:g} s"
        if getattr(client, "status", None) and client.status().get("state") == "loading":
            reason += " (the local model is still loading)"
        return LLMOutcome("timeout", None, {**_who(client), "wait_s": wait, "reason": reason})
    out = box[0]
    breaker.record(out.status != "unavailable")
    return LLMOutcome(out.status, out.skeleton, {**out.detail, "wait_s": wait})
