"""report.md from results.json: one section per member group, a table per member and
condition, and the summary counts."""
from __future__ import annotations

from typing import Dict, List, Optional

ARMS = ("none", "tif", "oracle", "kalman", "median")


def _f(x: Optional[float], digits: int = 2) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def _pct(x: Optional[float]) -> str:
    return "-" if x is None else f"{100 * x:.1f}%"


def _cell(s: Dict, clean: bool) -> str:
    if clean:
        return f"FPR {_pct(s['false_alarm_rate'])} · fe {_f(s['formation_error'], 3)}"
    return (f"{_f(s['f1'])} / {_f(s['precision'])} / {_f(s['recall'])} / "
            f"{_pct(s['false_alarm_rate'])} / {_f(s['formation_error'], 3)}")


def condition_table(cond: Dict, arms) -> List[str]:
    lines = ["| kind · process | " + " | ".join(arms) + " |",
             "|---|" + "---|" * len(arms)]
    for key, scen in cond["scenarios"].items():
        clean = scen["kind"] == "clean"
        cells = [(_cell(scen["arms"][a]["summary"], clean) if a in scen["arms"] else "")
                 for a in arms]
        lines.append(f"| {key} | " + " | ".join(cells) + " |")
    return lines


def member_section(name: str, m: Dict) -> List[str]:
    out = [f"### {name} ({m['group']})", "", m["description"], ""]
    spec = m["spec"]
    out.append(f"{spec['n']} drones, {spec['dims']}D, dt {spec['dt']} s, {spec['steps']} steps, "
               f"speed {spec['speed']} m/s, layout [{', '.join(spec['layout'])}], sensor noise "
               f"{spec['sensor_pos']} m / {spec['sensor_vel']} m/s.")
    fit = m.get("fit", {})
    if fit:
        out.append(f"TIF fit on {fit['baseline_flights']} clean flights: {fit['seconds']:.1f} s, "
                   f"thresholds {fit['thresholds']}, senders_per_frame "
                   f"{fit['senders_per_frame']}. Kalman q = {m['calibration']['kalman_q']:.4g}"
                   f" (baseline rejections {_pct(m['calibration']['kalman_rate'])}); median "
                   f"threshold {m['calibration']['median_threshold']:.3f} m.")
    s = m.get("summary", {})
    if s:
        out += ["", "**Summary**", ""]
        out += [f"- TIF F1 (nominal, pooled over kinds): independent {_f(s['tif_f1_independent'])}"
                f", bursts {_f(s['tif_f1_bursts'])}; takeover {_f(s.get('tif_f1_takeover'))}",
                "- clean FPR (nominal): " + ", ".join(
                    f"{a} {_pct(v)}" for a, v in s["clean_fpr"].items()),
                f"- TIF collateral FPR (nominal attacked flights): {_pct(s['tif_collateral'])}",
                f"- TIF clean FPR under noise3x: {_pct(s.get('tif_noise3x_fpr'))}",
                f"- scenarios where TIF's formation error is worse than no filter's: "
                f"{s['worse_than_none']} of {s['scenarios']} "
                f"({', '.join(s['worse_than_none_list']) or 'none'})",
                f"- of which worse by more than 1 cm: {len(s.get('worse_than_none_material', []))} "
                f"({', '.join(s.get('worse_than_none_material', [])) or 'none'})",
                f"- (kind, process) groups (nominal) where TIF is behind the Kalman gate on "
                f"formation error: {len(s['behind_kalman_fe'])} of {s['groups']} "
                f"({', '.join(s['behind_kalman_fe']) or 'none'}); on F1: "
                f"{len(s['behind_kalman_f1'])} ({', '.join(s['behind_kalman_f1']) or 'none'})",
                f"- TIF's share of the oracle's improvement: {_f(s['oracle_share'])} "
                f"(median {_f(s.get('oracle_share_median'))}; over "
                f"{s['oracle_share_scenarios']} scenarios with none - oracle > 0.005 m)",
                "- refused frames: " + (", ".join(
                    f"{c} {r}/{fr}" for c, (r, fr) in s["refused"].items()) or "none"),
                ]
        if s.get("error_texts"):
            out.append("- TIF errors (first texts): " + "; ".join(
                f"`{t}` x{k}" for t, k in s["error_texts"].items()))
    for cname, cond in m["conditions"].items():
        arms = [a for a in ARMS if any(a in sc["arms"] for sc in cond["scenarios"].values())]
        out += ["", f"#### {name} · {cname}", ""] + condition_table(cond, arms)
        tifs = [sc["arms"]["tif"]["summary"] for sc in cond["scenarios"].values()
                if "tif" in sc["arms"]]
        if tifs:
            out += ["", f"TIF frames refused: {sum(t['refused_frames'] for t in tifs)} of "
                    f"{sum(t['frames'] for t in tifs)}; RPC errors "
                    f"{sum(t['rpc_errors'] for t in tifs)}; messages left unscored "
                    f"{sum(t['unscored_messages'] for t in tifs)}."]
    if m.get("adaptive"):
        out += ["", f"#### {name} · adaptive attacker (takeover, white box)", "",
                "| arm | lie after 5 s | after 10 s | after 20 s | formation error | "
                "refused/errors |", "|---|---|---|---|---|---|"]
        for arm, a in m["adaptive"].items():
            out.append(f"| {arm} | {_f(a['lie_5s'])} m | {_f(a['lie_10s'])} m | "
                       f"{_f(a['lie_20s'])} m | {_f(a['formation_error'])} m | "
                       f"{a['rpc_errors']} |")
    out.append("")
    return out


def render(results: Dict) -> str:
    run = results["run"]
    out = ["# TIF trust service: the foreign simulator family", "",
           f"Server `{run['server']}`, {run['date']}; flights per scenario {run['flights']} "
           f"(changed conditions {run.get('condition_flights')}, adaptive "
           f"{run.get('adaptive_flights')}), "
           f"baseline flights {run['baseline_flights']}; run time {run.get('seconds', 0):.0f} s"
           f"{' (quick)' if run['quick'] else ''}.", "",
           "Cells: attacked rows `F1 / precision / recall / collateral FPR (false alarms among "
           "genuine messages of attacked flights) / formation error (m)`; clean rows `FPR · "
           "formation error`. `tif` is the service with its defaults (only the message layout "
           "set); `oracle` knows the labels; `kalman` and `median` are gates a user would build "
           "and calibrate on the same baseline.", ""]
    for group, title in (("development", "Development members"),
                         ("held-out", "Held-out members")):
        names = [n for n, m in results["members"].items() if m["group"] == group]
        if not names:
            continue
        out += [f"## {title}", ""]
        for n in names:
            out += member_section(n, results["members"][n])
    if results.get("checks"):
        out += ["## Harness sanity checks", ""] + [f"- {c}" for c in results["checks"]] + [""]
    return "\n".join(out)
