"""What every ``wmplan`` command shares: ``--json`` declared once, argument types, and the
mission, model and LLM client a planning command reads."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable

Handler = Callable[[argparse.Namespace], int]

# ``bench --disturbances`` default: every ``services.planning.evaluate.DISTURBANCES`` (a test
# checks it; the services load lazily, per subcommand, so the parser names them itself)
ALL_DISTURBANCES = "start,current"
# replan.REPLAN_SEARCHES, spelled here so that parsing imports no torch (a test checks they agree)
REPLAN_SEARCHES = ("local", "full")


def command(sub: argparse._SubParsersAction, name: str, help: str, func: Handler):
    """A subcommand parser with ``--json`` (machine-readable stdout, logs on stderr) that runs
    ``func``."""
    p = sub.add_parser(name, help=help)
    p.add_argument("--json", action="store_true", help="machine-readable output on stdout")
    p.set_defaults(func=func)
    return p


def emit(obj: dict, as_json: bool, text: str) -> None:
    """Print ``obj`` as JSON with ``as_json``, else ``text``."""
    print(json.dumps(obj, indent=2) if as_json else text)


def log(prefix: str) -> Callable[[str], None]:
    """A progress printer to stderr, ``[wmplan PREFIX] message``."""

    def say(msg: str) -> None:
        print(f"[wmplan {prefix}] {msg}", file=sys.stderr, flush=True)

    return say


def number(text: str) -> float:
    """A float from an argparse value, or argparse's error naming the text."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def steps(text: str) -> int:
    """argparse type: a whole number of steps, 0 or more."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{v} is below 0")
    return v


def floor_worlds(text: str) -> int:
    """argparse type: 0 (off) or a world count >= 2."""
    k = steps(text)
    if k == 1:
        raise argparse.ArgumentTypeError(f"{k}: the floor needs 0 (off) or at least 2 worlds")
    return k


def fraction(text: str) -> float:
    """argparse type: a number in [0, 1]."""
    v = number(text)
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"{v} is outside [0, 1]")
    return v


def positive_int(text: str) -> int:
    """argparse type: a whole number, 1 or more."""
    v = steps(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"{v} is below 1")
    return v


def disturbances(text: str) -> tuple[str, ...]:
    """``--disturbances``: 'none' or a comma list of known trial perturbations."""
    from services.planning.evaluate import check_disturbances

    names = () if text.strip() == "none" else tuple(t.strip() for t in text.split(",") if t.strip())
    try:
        return check_disturbances(names)
    except ValueError as exc:
        raise SystemExit(f"wmplan: {exc}, or none") from None


def load_mission(args: argparse.Namespace):
    """The mission of ``--file`` (validated, the platform defaulting to ``--platform``) or of
    ``--mission``; a clear exit naming the problem otherwise."""
    from pydantic import ValidationError

    from services.domain import Mission
    from services.scenarios import load_mission as scenario

    if args.file:
        try:
            with open(args.file) as fh:
                doc = json.load(fh)
        except (OSError, json.JSONDecodeError) as exc:
            raise SystemExit(f"wmplan: cannot read mission file {args.file}: {exc}") from exc
        doc.setdefault("platform", args.platform)
        try:
            return Mission.model_validate(doc)
        except ValidationError as exc:
            errs = "; ".join(
                f"{'.'.join(map(str, e['loc'])) or 'mission'}: {e['msg']}" for e in exc.errors()
            )
            raise SystemExit(f"wmplan: invalid mission {args.file}: {errs}") from exc
    try:
        return scenario(args.platform, args.mission)
    except KeyError as exc:
        raise SystemExit(f"wmplan: {exc.args[0]}") from exc


def llm_client(backend: str | None = None):
    """The skeleton LLM ``backend`` names (None: the one ``WMPLAN_LLM_BACKEND`` picks;
    ``services.llm.select``), with the CLI's ``WMPLAN_LLM_TIMEOUT_S`` (a local model's load
    included)."""
    from dataclasses import replace

    from app.settings import Settings
    from services.llm.select import LLMSelector

    st = Settings.from_env()
    cfg = st.llm_config()
    try:
        cfg = replace(cfg, backend=backend) if backend else cfg
    except ValueError as exc:
        raise SystemExit(f"wmplan: {exc}") from None
    return LLMSelector(cfg).client(st.llm_timeout_s)


def vlm_client():
    """The chart VLM: Ollama at ``WMPLAN_OLLAMA_HOST`` (the local model reads no images)."""
    from app.settings import Settings
    from services.llm import OllamaClient

    st = Settings.from_env()
    return OllamaClient(st.ollama_host, st.llm_model, st.vlm_timeout_s)


def planning_model(platform: str, sim: str | None):
    """The surrogate to plan with: for ``--sim hifi`` the fine-tuned ``P-hifi`` checkpoint when
    there is one (as the paper planned for GazeboSim), else the shipped one, said on stderr;
    with its step kernel (:func:`with_kernel`)."""
    from models.surrogate.checkpoint import checkpoint_path, load

    if sim == "hifi":
        if checkpoint_path(platform, "hifi").exists():
            print(
                f"[wmplan] planning {platform} with the hi-fi fine-tuned surrogate", file=sys.stderr
            )
            return with_kernel(load(platform, "hifi"))
        print(
            f"[wmplan] no {platform}-hifi checkpoint: planning with the analytical surrogate "
            f"(run `wmplan train --platform {platform} --hifi`)",
            file=sys.stderr,
        )
    return with_kernel(load(platform))


def with_kernel(model):
    """``model`` with its AOT step kernel attached, from the service's cache (``data_dir/
    kernels``; built there first on a new machine or model, said on stderr), unless the
    ``kernels`` setting is off."""
    from app.settings import Settings
    from models.surrogate import kernels

    st = Settings()
    if not st.kernels:
        return model
    cache = st.data_dir / "kernels"
    if not kernels.kernel_path(model, cache).exists():
        print(
            f"[wmplan] building the {model.vehicle.name} step kernel under {cache} (once per "
            "machine and model, 20-50 s)",
            file=sys.stderr,
        )
    what = kernels.prepare(model, cache)
    if what.startswith("failed"):
        print(f"[wmplan] {model.vehicle.name} step kernel {what}: eager rollouts", file=sys.stderr)
    return model
