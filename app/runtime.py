"""What a running API or worker process holds: settings, the database, loaded world models,
the LLM client. Built once per process (``Runtime.start``)."""

from __future__ import annotations

import logging
import threading
import warnings
from dataclasses import dataclass, field

from app.db import Database
from app.settings import Settings
from models.surrogate import HybridSurrogate

log = logging.getLogger("wmplan")


@dataclass
class Runtime:
    settings: Settings
    db: Database
    embedded: bool = False
    _models: dict[str, HybridSurrogate] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    @classmethod
    def start(cls, settings: Settings, migrate: bool = True) -> Runtime:
        """Resolve the database (embedded when ``WMPLAN_DATABASE_URL`` is unset) and migrate."""
        url, embedded = settings.database_url, False
        if not url:
            from app.embedded import start_postgres

            with warnings.catch_warnings():  # platformdirs: no XDG_RUNTIME_DIR in containers
                warnings.simplefilter("ignore")
                url = start_postgres(settings.data_dir)
            embedded = True
        if migrate:
            from app.migrate import upgrade

            upgrade(url)
        return cls(settings, Database(url), embedded)

    def model(self, platform: str) -> HybridSurrogate:
        """The platform's shipped surrogate, loaded once per process (thread-safe)."""
        with self._lock:
            if platform not in self._models:
                from models.checkpoint_io import load

                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    self._models[platform] = load(platform)
                for w in caught:
                    log.warning("%s", w.message)
            return self._models[platform]

    def llm_client(self):
        from services.llm import LLMClient

        st = self.settings
        return LLMClient(st.ollama_host, st.llm_model, st.llm_timeout_s)
