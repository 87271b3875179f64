"""Draws docs/loop.svg, the picture of one control cycle on the README's first screen.

Run it after the loop changes (``python docs/loop.py``): the SVG is committed, so a reader
needs no matplotlib. The output is deterministic (no date, fixed ids), so a redraw that
changes nothing changes no byte. The frames and objects are those of configs/crane.dbc with
the default network file (docs/canopen.md).
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402 - after the backend is chosen
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch  # noqa: E402

OUT = Path(__file__).with_name("loop.svg")
BUS_Y = 2.2        # the CAN bus line, in the figure's data units (14 x 5.4)
CONTROLLER = "#dbe9f6"
DRIVE = "#fbe3cf"
PLANT = "#e3f1dc"


def box(ax, x, y, w, h, colour, title, lines):
    ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.02,rounding_size=0.12",
                                fc=colour, ec="#333333", lw=1.2))
    ax.text(x + w / 2, y + h - 0.28, title, ha="center", va="top", fontsize=10.5,
            fontweight="bold")
    ax.text(x + w / 2, y + h - 0.68, "\n".join(lines), ha="center", va="top", fontsize=8.5,
            linespacing=1.35)


def arrow(ax, x0, y0, x1, y1, colour="#222222", style="-|>", lw=1.4):
    ax.add_patch(FancyArrowPatch((x0, y0), (x1, y1), arrowstyle=style, mutation_scale=13,
                                 color=colour, lw=lw, shrinkA=0, shrinkB=0))


def frame(ax, x, y_from, y_to, label, colour):
    """A frame between a process and the bus: an arrow and its label to the right."""
    arrow(ax, x, y_from, x, y_to, colour)
    ax.text(x + 0.08, (y_from + y_to) / 2, label, fontsize=8, color=colour, va="center",
            ha="left", linespacing=1.25)


def draw() -> plt.Figure:
    fig = plt.figure(figsize=(10.5, 4.05))
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(0, 14)
    ax.set_ylim(0, 5.4)
    ax.axis("off")

    box(ax, 0.2, 3.2, 4.6, 2.05, CONTROLLER, "controller process  (hil/control/)",
        ["CANopen master, owns the SYNC clock (1 kHz)",
         "AFSMC law, eq. (22)  (controller/)",
         "3  u[k] from x[k], phi[k]; velocities and",
         "sigma_dot estimated from the samples"])
    box(ax, 6.0, 3.2, 4.3, 2.05, DRIVE, "drive process  (hil/drive/)",
        ["CiA 402 servo drive, node 1",
         "(mode 10: cyclic synchronous torque)",
         "CiA 406 angle encoder, node 2",
         "on SYNC k: step FMU, apply RPDO, send TPDOs"])
    box(ax, 11.2, 3.2, 2.6, 2.05, PLANT, "crane FMU  (fmu/)",
        ["FMI 2.0 co-simulation,", "eq. (25), RK4 in C,", "stepped by fmpy", "(hil/plant/)"])

    arrow(ax, 10.3, 4.45, 11.2, 4.45)
    ax.text(10.75, 4.55, "force", ha="center", fontsize=8)
    arrow(ax, 11.2, 3.9, 10.3, 3.9)
    ax.text(10.75, 3.65, "x, phi", ha="center", fontsize=8)

    ax.plot([0.2, 13.8], [BUS_Y, BUS_Y], color="#555555", lw=5, solid_capstyle="round")
    ax.text(13.8, BUS_Y - 0.32, "CAN bus: UDP multicast in a private netns, vcan0, a real can0",
            ha="right", va="top", fontsize=8.5, style="italic")

    frame(ax, 0.6, 3.2, BUS_Y, "1  SYNC 0x080\n   counter k", "#1f4e8c")
    frame(ax, 3.75, 3.2, BUS_Y, "4  RPDO 0x201\n   controlword,\n   target torque u[k]",
          "#1f4e8c")
    frame(ax, 2.3, BUS_Y, 3.2, "2  TPDOs\n   x[k], phi[k]", "#1f4e8c")
    frame(ax, 6.5, BUS_Y, 3.2, "SYNC k,\nRPDO", "#8c4a1f")
    frame(ax, 8.5, 3.2, BUS_Y, "2  TPDO 0x181: statusword, x\n    TPDO 0x182: phi", "#8c4a1f")

    ax.text(0.25, 1.35, "One cycle, 1 ms: (1) the controller sends SYNC k at its tick;"
            " (2) the drive steps the FMU to SYNC k with the force in effect and answers with the"
            " state at SYNC k;", fontsize=8.5, va="top")
    ax.text(0.25, 0.95, "(3) the controller steps the law on it; (4) its RPDO reaches the drive"
            " before SYNC k+1, from which the force acts: one cycle of delay, as the MIL run"
            " models it.", fontsize=8.5, va="top")
    ax.text(0.25, 0.45, "Real time: ticks at t0 + k T, SCHED_FIFO, TPDOs awaited until 60 % of"
            " the period.  Lockstep: each SYNC advances the crane by exactly T; equals MIL bit"
            " for bit.", fontsize=8.5, va="top", color="#444444")
    return fig


def main(out: Path = OUT) -> None:
    plt.rcParams["svg.hashsalt"] = "crane-hil-loop"
    plt.rcParams["svg.fonttype"] = "none"  # text stays text: small, searchable
    fig = draw()
    fig.savefig(out, format=out.suffix[1:], metadata={"Date": None} if out.suffix == ".svg"
                else None)
    plt.close(fig)
    print(out)


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else OUT)
