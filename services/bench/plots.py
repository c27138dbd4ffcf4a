"""Trajectory figures of a bench run, like the paper's Figure 3: per mission a top-down view
(East right, North up) of the true obstacles (filled), the planner's inflated boxes (dashed),
start, goal with its 1 m reach circle, and every planner's executed trials; the AUV adds a 3-D
view (depth down)."""

from __future__ import annotations

from pathlib import Path

from services.domain import Mission

COLORS = {
    "grad_mpc": "tab:green",
    "gradient": "tab:blue",
    "uniform": "tab:orange",
    "gradient_robust": "tab:purple",
    "no_wm": "tab:red",
}


def plot_mission(mission: Mission, rows: list[dict], path: Path) -> Path:
    """``rows``: this mission's bench rows (one per planner, each with ``trials[].executed``
    1 Hz positions). Writes a PNG; returns its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    auv = mission.platform == "auv"
    fig = plt.figure(figsize=(12 if auv else 7, 6))
    ax = fig.add_subplot(1, 2 if auv else 1, 1)
    for b in mission.boxes_true:  # (north, east) -> plot (east, north)
        ax.add_patch(
            Rectangle(
                (b.center[1] - b.half[1], b.center[0] - b.half[0]),
                2 * b.half[1],
                2 * b.half[0],
                color="0.35",
                alpha=0.8,
            )
        )
    for c in mission.cylinders_true:
        ax.add_patch(Circle((c.center[1], c.center[0]), c.radius, color="0.35", alpha=0.8))
    for b in mission.boxes:
        ax.add_patch(
            Rectangle(
                (b.center[1] - b.half[1], b.center[0] - b.half[0]),
                2 * b.half[1],
                2 * b.half[0],
                fill=False,
                ls="--",
                ec="0.5",
            )
        )
    ax.add_patch(Circle((mission.goal[1], mission.goal[0]), 1.0, fill=False, ec="k", ls=":"))
    ax.plot(mission.start[1], mission.start[0], "ks", label="start")
    ax.plot(mission.goal[1], mission.goal[0], "k*", ms=12, label="goal")
    for row in rows:
        col = COLORS.get(row["planner"], "k")
        for i, tr in enumerate(row["trials"]):
            p = tr["executed"]
            ax.plot(
                [q[1] for q in p],
                [q[0] for q in p],
                color=col,
                lw=1.2,
                alpha=0.8,
                label=row["planner"] if i == 0 else None,
            )
    ax.set_aspect("equal")
    ax.set_xlabel("East [m]")
    ax.set_ylabel("North [m]")
    ax.set_title(f"{mission.platform} {mission.name}")
    ax.legend(loc="best", fontsize=8)
    if auv:
        ax3 = fig.add_subplot(1, 2, 2, projection="3d")
        for row in rows:
            col = COLORS.get(row["planner"], "k")
            for tr in row["trials"]:
                p = tr["executed"]
                ax3.plot([q[1] for q in p], [q[0] for q in p], [q[2] for q in p], color=col, lw=1.0)
        ax3.scatter(
            [mission.goal[1]], [mission.goal[0]], [mission.goal[2]], marker="*", s=80, color="k"
        )
        ax3.invert_zaxis()
        ax3.set_xlabel("East [m]")
        ax3.set_ylabel("North [m]")
        ax3.set_zlabel("depth [m]")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_plots(doc: dict, missions: dict[str, list[Mission]], out: Path) -> list[Path]:
    """One PNG per (platform, mission) of the bench ``doc`` under ``out/plots``."""
    files = []
    for platform, ms in missions.items():
        for m in ms:
            rows = [
                r for r in doc["missions"] if r["platform"] == platform and r["mission"] == m.name
            ]
            if rows:
                files.append(plot_mission(m, rows, out / "plots" / f"{platform}_{m.name}.png"))
    return files
