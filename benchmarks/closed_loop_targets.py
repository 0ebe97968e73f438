"""Issue 42's targets, per speed, from a folder of `robustness` reports and flat checks:

    for v in 1 3 5 7 9; do
      python -m mjx_cpg.evaluate closed-loop --speed $v --feedback all --json > DIR/flat-v$v.json
      python -m mjx_cpg.robustness closed-loop --speed $v --backend mujoco --out DIR/v$v
    done
    python benchmarks/closed_loop_targets.py DIR > DIR/targets.md

"closed" is the entry's own gains (the report's `searched` row), "open" the open loop."""

import json
import pathlib
import re
import sys

PAPER_PUSH_N = 25.0
SEARCHED_SLOPE_DEG = 12  # scenarios.CLOSED_LOOP_ITEMS' steepest


def within_searched_slopes(case: str) -> bool:
    """False for a slope steeper than the search's steepest (SEARCHED_SLOPE_DEG): held out, as
    issue 42 defines it, is the cases between the searched values; the steeper slopes are the
    slope sweep's."""
    m = re.fullmatch(r"slope ([-+]?\d+) deg", case)
    return not (m and abs(int(m.group(1))) > SEARCHED_SLOPE_DEG)


def inside_search(controller: dict, n_held_out: int) -> tuple[int, int]:
    """(survived, cases) of the held-out walks (the report's last n_held_out) within the
    searched slopes."""
    w = controller["walks"]
    kept = [fell for case, fell in zip(w["case"][-n_held_out:], w["fell"][-n_held_out:])
            if within_searched_slopes(case)]
    return kept.count(False), len(kept)


def row(folder: pathlib.Path, v: int) -> str:
    flat = json.loads((folder / f"flat-v{v}.json").read_text())
    r = json.loads((folder / f"v{v}" / "robustness.json").read_text())
    closed, open_ = r["controllers"]["searched"], r["controllers"]["open loop"]
    cs, os_ = closed["summary"], open_["summary"]
    walked = [s for s in cs["slopes_survived_deg"] if -10 <= s <= 10]
    forces = r["push_forces_n"]
    paper = ["yes" if p["survived"][forces.index(PAPER_PUSH_N)] else "no"
             for p in cs["pushes"].values()]
    impulses = " / ".join(f"{c['largest_survived_impulse_Ns']:.2f} vs "
                          f"{o['largest_survived_impulse_Ns']:.2f}"
                          for c, o in zip(cs["pushes"].values(), os_["pushes"].values()))
    ws = closed["workspace"]
    ws_text = ("crossed" if ws["crossed"] else f"fell {ws['fall_time_s']:.1f} s" if ws["fell"]
               else f"up, x {ws['farthest_x_m']:.2f} m")

    def share(s, name):
        return s["sets"][name]["survived"], s["sets"][name]["cases"]

    bodies = [g["body"] for s in ("closed-loop", "held-out")
              for g in [cs["sets"][s]["by_group"]] if "body" in g]
    body = f"{sum(b['survived'] for b in bodies)}/{sum(b['cases'] for b in bodies)}"
    (sc, n_s), (so, _) = share(cs, "closed-loop"), share(os_, "closed-loop")
    (hc, n_h), (ho, _) = share(cs, "held-out"), share(os_, "held-out")
    inside = (inside_search(closed, n_h), inside_search(open_, n_h))
    allc = closed["walks"]["fell"].count(False)
    allo = open_["walks"]["fell"].count(False)
    return (f"| {v} | {flat['velocity_cm_s']:.2f}, {flat['fitness']:.3f} ({flat['fitness_reason']})"
            f" | {len(walked)} (contiguous {cs['steepest_descent_deg']:+d}..{cs['steepest_ascent_deg']:+d};"
            f" open {os_['steepest_descent_deg']:+d}..{os_['steepest_ascent_deg']:+d}) | {ws_text} | "
            f"{'/'.join(paper)} | {impulses} | {body} | {sc} / {so} of {n_s} | {hc} / {ho} of {n_h}"
            f" | {inside[0][0]} / {inside[1][0]} of {inside[0][1]}"
            f" | {allc} / {allo} of {len(closed['walks']['fell'])} |")


def main(folder: str) -> None:
    f = pathlib.Path(folder)
    print("| speed | flat check (cm/s, fitness) | slopes walked 30 s (of -10..+10: 21) | "
          "workspace 60 s | paper's push survived (front/left/back/right) | largest push "
          "impulse, closed vs open (N s) | bodies survived | search worlds, closed / open | "
          "held out, closed / open | held out less the slopes beyond the searched +/-12 deg, "
          "closed / open | report cases, closed / open |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for v in (1, 3, 5, 7, 9):  # the speeds the folder has reports of
        if (f / f"flat-v{v}.json").exists():
            print(row(f, v))


if __name__ == "__main__":
    main(sys.argv[1])
