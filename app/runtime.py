"""What a running API or worker process holds: settings, the database, loaded world models,
the LLM client. Built once per process (``Runtime.start``)."""

from __future__ import annotations

import logging
import threading
import time
import warnings
from dataclasses import dataclass, field

from app.db import Database
from app.settings import Settings
from models.surrogate import HybridSurrogate
from services.llm.breaker import CircuitBreaker
from services.llm.select import LLMSelector

log = logging.getLogger("wmplan")


def open_graph(st: Settings):
    """A :class:`services.graph.store.GraphStore` on ``WMPLAN_NEO4J_URI``, or on the embedded
    ArcadeDB started (or attached to) under ``data_dir``."""
    from services.graph.store import GraphStore

    if st.neo4j_uri:
        return GraphStore(
            st.neo4j_uri, st.neo4j_user, st.neo4j_password, st.neo4j_database, st.graph_timeout_s
        )
    from app.embedded.graph import start_graph

    g = start_graph(st.data_dir)
    return GraphStore(g.uri, g.user, g.password, g.database, st.graph_timeout_s)


@dataclass
class Runtime:
    settings: Settings
    db: Database
    embedded: bool = False
    _models: dict[str, HybridSurrogate] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _compiled: set[str] = field(default_factory=set)  # platforms whose step is compiled
    _kernels: dict[str, str] = field(default_factory=dict)  # platform: kernels.prepare's answer
    _graph: object | None = None  # services.graph.store.GraphStore, opened on first use
    _breaker: CircuitBreaker | None = None
    _llm: LLMSelector | None = None

    @classmethod
    def start(cls, settings: Settings, migrate: bool = True, long_running: bool = False) -> Runtime:
        """Resolve the database (embedded when ``WMPLAN_DATABASE_URL`` is unset) and migrate.
        ``long_running`` (serve, worker): an embedded server gets a watchdog that stops it
        however this process ends."""
        url, embedded = settings.database_url, False
        if not url:
            from app.embedded.postgres import start_postgres

            with warnings.catch_warnings():  # platformdirs: no XDG_RUNTIME_DIR in containers
                warnings.simplefilter("ignore")
                url = start_postgres(settings.data_dir, watchdog=long_running)
            embedded = True
        if migrate:
            from app.migrate import upgrade

            upgrade(url)
        return cls(settings, Database(url), embedded)

    def model(self, platform: str) -> HybridSurrogate:
        """The platform's shipped surrogate, loaded once per process (thread-safe)."""
        with self._lock:
            if platform not in self._models:
                from models.surrogate.checkpoint import load

                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    self._models[platform] = load(platform)
                for w in caught:
                    log.warning("%s", w.message)
            return self._models[platform]

    def warm_up(self, platforms: tuple[str, ...] = ("asv", "auv")) -> None:
        """Load the models and, with ``kernels`` on, their step kernels (milliseconds from the
        cache under ``data_dir/kernels``; 20-50 s a platform to build on a new machine or
        model), so plans run fast from the first; then, with ``compile`` on, compile their
        rollouts and the planner's compiled helpers (a minute or two per platform on a cold
        inductor cache) rather than inside a plan (``warm_up_compiled``)."""
        from models.surrogate import kernels

        if self.settings.kernels:
            for p in platforms:
                t0 = time.perf_counter()
                self._kernels[p] = kernels.prepare(
                    self.model(p), self.settings.data_dir / "kernels"
                )
                log.info(
                    "%s step kernel: %s (%.1f s)", p, self._kernels[p], time.perf_counter() - t0
                )
        if self.settings.compile:
            for p in platforms:
                self._compile(p)

    def _compile(self, p: str) -> None:
        import torch

        from services.planning.planner import warm_up_compiled

        model = self.model(p)
        t0 = time.perf_counter()
        n_pose = len(model.vehicle.pos_idx) + len(model.ang_idx)
        # Two batch sizes: the second call recompiles once with a symbolic batch size, which
        # then serves every batch (the first graph is specialized to its size).
        for B in (3, 7):
            x0 = model.vehicle.rest_state(torch.zeros(B, n_pose))
            with torch.no_grad():
                model.rollout(
                    x0, torch.zeros(B, 2, model.vehicle.action_dim), torch.zeros(5), compiled=True
                )
        warm_up_compiled(model, p)
        self._compiled.add(p)
        log.info("compiled the %s rollouts in %.1f s", p, time.perf_counter() - t0)

    def compiled(self, platform: str) -> bool:
        """Use the compiled step? Only once :meth:`warm_up` compiled it: until then rollouts
        run on the step kernel or eager (two threads must not compile one function at once)."""
        return self.settings.compile and platform in self._compiled

    def rollouts(self, platform: str) -> str:
        """How this process's rollouts of ``platform`` run now: ``compiled`` (torch.compile),
        ``kernel`` (the AOT step kernel) or ``eager``."""
        model = self._models.get(platform)
        if model is None:
            return "compiled" if self.compiled(platform) else "eager"
        return model.rollout_mode(self.compiled(platform))

    def kernel_status(self, platform: str) -> str | None:
        return self._kernels.get(platform)

    def warm_up_in_background(self) -> threading.Thread:
        t = threading.Thread(target=self.warm_up, name="wmplan-warm-up", daemon=True)
        t.start()
        return t

    def graph(self):
        """The knowledge-graph store (:func:`open_graph`), opened on first use."""
        with self._lock:
            if self._graph is None:
                self._graph = open_graph(self.settings)
            return self._graph

    def graph_started(self) -> bool:
        return self._graph is not None

    @property
    def llm(self) -> LLMSelector:
        """This process's LLM backends (``WMPLAN_LLM_BACKEND``), one local model at most."""
        cfg = self.settings.llm_config()
        with self._lock:
            if self._llm is None or self._llm.config != cfg:  # settings changed (tests)
                self._llm = LLMSelector(cfg)
            return self._llm

    def llm_client(self):
        """A client for a plan's one call and the plan's deadline for it. The plan stops
        waiting at the deadline (``llm_skeleton_within``); the client's own timeout, a little
        later, ends the abandoned request (or the local model's generation)."""
        backend = self.llm.resolve()
        deadline = self.settings.llm_deadline_for(backend)
        return self.llm.client(deadline + 2.0, backend), deadline

    def prepare_llm(self) -> None:
        """Start loading the local model now where plans may use it (serve, worker)."""
        try:
            self.llm.prepare(self.settings.llm_deadline_for("local") + 2.0)
        except Exception as exc:  # planning goes on with geometric skeletons, and says so
            log.warning("the local LLM could not be prepared: %s", exc)

    @property
    def llm_breaker(self) -> CircuitBreaker:
        """This process's LLM circuit breaker (shared by its plan jobs)."""
        with self._lock:
            if self._breaker is None:
                st = self.settings
                self._breaker = CircuitBreaker(st.llm_breaker_failures, st.llm_breaker_cooldown_s)
            return self._breaker
