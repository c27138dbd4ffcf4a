"""``wmplan map render | ingest | fetch | eval``: chart rasters to obstacle boxes."""

from __future__ import annotations

import argparse
import sys

from app.cli.common import command, emit, vlm_client


def cmd_map_render(args: argparse.Namespace) -> int:
    from PIL import Image

    from services.mapping.render import render, scene_for
    from services.scenarios import load_mission

    m = load_mission("asv", args.mission)
    raster = render(scene_for(m), seed=args.seed)
    Image.fromarray(raster.pixels).save(args.out)
    doc = {
        "image": args.out,
        "georef": raster.georef.model_dump(exclude_none=True),
        "start": m.start,
        "goal": m.goal,
    }
    emit(doc, args.json, f"wrote {args.out}; georef {doc['georef']}")
    return 0


def cmd_map_ingest(args: argparse.Namespace) -> int:
    from pathlib import Path

    from app.jobs.maps import ingest_with, write_graph
    from app.settings import Settings
    from services.domain import Environment
    from services.forecast.base import ForecastUnavailable
    from services.mapping.raster import Georef, MapInputError, load_raster

    st = Settings.from_env()
    map_id = Path(args.image).stem
    try:
        georef = Georef(
            m_per_px=args.m_per_px,
            top_left_ned=args.top_left_ned,
            top_left_latlon=args.top_left_latlon,
            origin_latlon=args.origin_latlon,
        )
        raster = load_raster(Path(args.image).read_bytes(), georef)
        env = (
            Environment.model_validate_json(Path(args.environment).read_text())
            if args.environment
            else Environment()
        )

        def say(note: str) -> None:
            print(f"[wmplan map] {note}", file=sys.stderr)

        res, doc = ingest_with(
            st,
            raster,
            args.start,
            args.goal,
            args.classifier,
            args.forecast,
            env,
            map_id,
            progress=say,
        )
    except (OSError, ValueError, MapInputError, ForecastUnavailable) as exc:
        print(f"wmplan map ingest: {exc}", file=sys.stderr)
        return 2
    if args.graph:
        from app.runtime import open_graph

        doc["graph"] = write_graph(open_graph(st), map_id, res, {"summary": res.summary})
    text = (
        f"{len(res.cells)} cells ({res.classifier}), {len(res.boxes)} boxes\n"
        f"{res.summary}\n"
        + "\n".join(f"  {b.label}: center {b.center} half {b.half}" for b in res.boxes)
    )
    emit(doc, args.json, text)
    return 0


def cmd_map_fetch(args: argparse.Namespace) -> int:
    from pathlib import Path

    from PIL import Image

    from app.settings import Settings
    from services.mapping.kartverket import ATTRIBUTION, KartverketCharts
    from services.mapping.raster import MapInputError

    st = Settings.from_env()
    if not st.user_agent:
        print(
            "wmplan map fetch: set WMPLAN_USER_AGENT (identify this service and a contact)",
            file=sys.stderr,
        )
        return 2
    charts = KartverketCharts(
        st.user_agent, st.data_dir / "cache" / "kartverket", base_url=args.base_url
    )
    try:
        raster = charts.chart(
            tuple(args.origin_latlon),
            tuple(args.north),
            tuple(args.east),
            zoom=args.zoom,
            m_per_px=args.m_per_px,
        )
    except MapInputError as exc:
        print(f"wmplan map fetch: {exc}", file=sys.stderr)
        return 2
    finally:
        charts.close()
    Image.fromarray(raster.pixels).save(args.out)
    doc = {
        "image": args.out,
        "georef": raster.georef.model_dump(exclude_none=True),
        "tiles_fetched": charts.requests,
        "attribution": ATTRIBUTION,
    }
    emit(
        doc,
        args.json,
        f"wrote {args.out} ({charts.requests} tiles fetched); "
        f"georef {doc['georef']}; {ATTRIBUTION}",
    )
    return 0 if Path(args.out).exists() else 1


def cmd_map_eval(args: argparse.Namespace) -> int:
    from services.mapping.chart_classifier import ChartColourClassifier
    from services.mapping.evaluation import evaluate

    clf = ChartColourClassifier()
    if args.classifier == "vlm":
        from services.mapping.vlm import VLMClassifier

        clf = VLMClassifier(vlm_client(), clf)
    doc = evaluate(clf)
    text = (
        f"{doc['cells']} cells, classifier {doc['classifier']}: navigable accuracy "
        f"{doc['navigable_accuracy']:.3f} (target >= 0.96), six-class "
        f"{doc['six_class_accuracy']:.3f} (>= 0.87), box max error "
        f"{doc['box_max_error_m']:.2f} m (<= 0.75); missed: "
        f"{doc['boxes_missed'] or 'none'}"
    )
    emit(doc, args.json, text)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """``map`` and its subcommands."""
    p_map = sub.add_parser("map", help="map ingest: chart raster -> obstacle boxes")
    msub = p_map.add_subparsers(dest="map_cmd", required=True)
    p_mi = command(
        msub, "ingest", "run the map pipeline on an image (no service needed)", cmd_map_ingest
    )
    p_mi.add_argument("--image", required=True, help="PNG or JPEG chart raster")
    p_mi.add_argument("--m-per-px", type=float, required=True, help="metres per pixel")
    where = p_mi.add_mutually_exclusive_group(required=True)
    where.add_argument("--top-left-ned", type=float, nargs=2, metavar=("NORTH", "EAST"))
    where.add_argument("--top-left-latlon", type=float, nargs=2, metavar=("LAT", "LON"))
    p_mi.add_argument(
        "--origin-latlon",
        type=float,
        nargs=2,
        metavar=("LAT", "LON"),
        help="the mission frame's origin (needed for live forecasts)",
    )
    p_mi.add_argument("--start", type=float, nargs=2, required=True, metavar=("NORTH", "EAST"))
    p_mi.add_argument("--goal", type=float, nargs=2, required=True, metavar=("NORTH", "EAST"))
    p_mi.add_argument(
        "--classifier",
        choices=("auto", "chart"),
        default="auto",
        help="auto: the VLM when Ollama answers, else chart colours",
    )
    p_mi.add_argument("--forecast", choices=("scenario", "metno", "copernicus"), default="scenario")
    p_mi.add_argument("--environment", help="environment JSON for the scenario forecast")
    p_mi.add_argument(
        "--graph",
        action="store_true",
        help="also write the knowledge graph (WMPLAN_NEO4J_URI or embedded)",
    )
    p_me = command(msub, "eval", "accuracy on the labelled evaluation set", cmd_map_eval)
    p_me.add_argument("--classifier", choices=("chart", "vlm"), default="chart")
    p_mf = command(
        msub, "fetch", "Kartverket sea-chart tiles -> a georeferenced PNG", cmd_map_fetch
    )
    p_mf.add_argument(
        "--origin-latlon",
        type=float,
        nargs=2,
        required=True,
        metavar=("LAT", "LON"),
        help="the mission frame's origin",
    )
    p_mf.add_argument("--north", type=float, nargs=2, required=True, metavar=("MIN", "MAX"))
    p_mf.add_argument("--east", type=float, nargs=2, required=True, metavar=("MIN", "MAX"))
    p_mf.add_argument("--zoom", type=int, default=18)
    p_mf.add_argument("--m-per-px", type=float, default=0.1)
    p_mf.add_argument("--base-url", default="https://cache.kartverket.no/v1/wmts/1.0.0")
    p_mf.add_argument("--out", required=True, help="PNG path")
    p_mr = command(
        msub, "render", "draw a benchmark mission's scene as a chart image", cmd_map_render
    )
    p_mr.add_argument("--mission", required=True, help="an ASV mission name")
    p_mr.add_argument("--out", required=True, help="PNG path")
    p_mr.add_argument("--seed", type=int, default=0)
