"""Writes docs/foxglove-layout.json, the layout the README and docs/viewer.md ship:
``python docs/foxglove_layout.py`` (writes the file; tests/test_viewer_logs.py checks the two agree).

Four tabs, each for one file of a paper run: "Validation, linear" (validation_linear.mcap) and
"Validation, JSBSim" (validation_jsbsim.mcap): per task 1-12 the altitude of every controller over
the flight's own time (the task's clock as the custom x axis), the internals of task 6, the flight
table; "Evaluation, best policies" (evaluation.mcap): the same for the four evaluation signals;
"Learning" (run.mcap): the evaluation score per stage, the training returns per stage, the events,
the replay context. Colors are fixed per controller (HRL+options orange, HRL blue, classical green,
hybrid HRL+options purple, hybrid HRL brown, the reference grey; commands in the light shade), since a panel's legend is off where it would
cover the flights.
"""

from __future__ import annotations

import json
from pathlib import Path

OUT = Path(__file__).resolve().parent / "foxglove-layout.json"

cfg = {}
n = [0]


def pid(kind):
    n[0] += 1
    return f"{kind}!f16rl{n[0]:02d}"


def plot(title, paths, legend=False, x=None):
    k = pid("Plot")
    c = {"foxglovePanelTitle": title, "lichtblickPanelTitle": title, "title": title,
         "paths": [dict({"value": v, "enabled": True, "timestampMethod": "receiveTime", "label": lab,
                         "showLine": x is None, "lineSize": 1.0}, **({"color": col} if col else {}))
                   for v, lab, col in paths],
         "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": legend,
         "legendDisplay": "left" if legend else "none",
         "showPlotValuesInLegend": False, "isSynced": x is None, "xAxisVal": "timestamp", "sidebarDimension": 190}
    if x is not None:
        c["xAxisVal"] = "custom"
        c["xAxisPath"] = {"value": x, "enabled": True}
        c["xAxisLabel"] = "t [s]"
    cfg[k] = c
    return k


def table(title, path):
    k = pid("Table")
    cfg[k] = {"foxglovePanelTitle": title, "lichtblickPanelTitle": title, "topicPath": path}
    return k


def raw(title, topic):
    k = pid("RawMessages")
    cfg[k] = {"foxglovePanelTitle": title, "lichtblickPanelTitle": title, "topicPath": topic, "diffEnabled": False,
              "diffMethod": "custom", "diffTopicPath": "", "showFullMessageForDiff": False}
    return k


def split(a, b, direction, pct):
    return {"first": a, "second": b, "direction": direction, "splitPercentage": pct}


def stack(items, direction="column"):
    if len(items) == 1:
        return items[0]
    return split(items[0], stack(items[1:], direction), direction, round(100 / len(items), 1))


GREY, ORANGE, BLUE, GREEN, PURPLE, BROWN = "#7f7f7f", "#f28e2b", "#4e79a7", "#59a14f", "#b07aa1", "#9c755f"
LIGHT = {ORANGE: "#ffbe7d", BLUE: "#a0cbe8"}
COLOR_NAMES = {ORANGE: "orange", BLUE: "blue", GREEN: "green", PURPLE: "purple", BROWN: "brown"}
#: every controller the README's main command (`f16rl paper --quick`) validates, in drawing order
CONTROLLERS = [("hrl_options", "HRL+options", ORANGE), ("hrl", "HRL", BLUE),
               ("hybrid_hrl_options", "hybrid HRL+options", PURPLE), ("hybrid_hrl", "hybrid HRL", BROWN),
               ("classical", "classical", GREEN)]
LEARNED = [c for c in CONTROLLERS if c[0] != "classical"]


def flights_tab(kind, plant, controllers, flights, names, detail, file, title, cols):
    def topic(s, f):
        return f"/{kind}/{plant}/{s}/h_gamma/{f}/series"
    def clock(f):
        return f"/{kind}/{plant}/{f}/clock"
    first = controllers[0][0]
    key = "grey reference, " + ", ".join(f"{COLOR_NAMES[c]} {lab}" for _, lab, c in controllers)
    grid = []
    for i, (f, name) in enumerate(zip(flights, names)):
        title_h = f"{name}: altitude h [m] over the flight's t [s]" + (f" ({key})" if i == 0 else "")
        grid.append(plot(title_h, [(topic(first, f) + ".h_ref", "h_ref", GREY)]
                         + [(topic(s, f) + ".h", f"h {lab}", col) for s, lab, col in controllers], legend=False,
                         x=clock(f) + ".t"))
    two = controllers[:2]
    d, dname = detail
    inner = []
    key1 = key.split(", ", 1)[1]
    key2 = "light: the command, dark: the response; " + ", ".join(f"{COLOR_NAMES[c]} {lab}" for _, lab, c in two)
    inner.append(plot(f"{dname}: h_gamma's error h_err [m] ({key1})",
                      [(topic(s, d) + ".h_err", f"h_err {lab}", col) for s, lab, col in controllers], False,
                      clock(d) + ".t"))
    for field, label in (("gamma", "flight-path angle gamma [deg]: h_gamma's command, the response"),
                         ("q", "pitch rate q [deg/s]: gamma_q's command, the response")):
        inner.append(plot(f"{dname}: {label} ({key2})",
                          [(topic(s, d) + f".{field}_ref", f"{field}_ref {lab}", LIGHT[col]) for s, lab, col in two]
                          + [(topic(s, d) + f".{field}", f"{field} {lab}", col) for s, lab, col in two], False,
                          clock(d) + ".t"))
    inner.append(plot(f"{dname}: elevator [deg]: q_delta_e's command, the position ({key2})",
                      [(topic(s, d) + ".delta_e_cmd", f"delta_e_cmd {lab}", LIGHT[col]) for s, lab, col in two]
                      + [(topic(s, d) + ".delta_e", f"delta_e {lab}", col) for s, lab, col in two], False,
                      clock(d) + ".t"))
    t = table(f"{file}: its {kind} flights on {plant} (episode, task, controller, score, termination)",
              f"/{kind}/{plant}/flights.flights")
    rows = [stack(grid[i:i + cols], "row") for i in range(0, len(grid), cols)]
    top = stack(rows)
    return {"title": title, "layout": split(split(top, stack(inner, "row"), "column", 64 if len(rows) > 1 else 45),
                                            t, "column", 82)}


TASKS = [f"task{k:02d}" for k in range(1, 13)]
TASK_NAMES = [f"task {k}" + (" (held out)" if k > 6 else "") for k in range(1, 13)]
SIGNALS = ["doublet", "3211", "ramp", "sine"]
tabs = [flights_tab("validation", "linear", CONTROLLERS, TASKS, TASK_NAMES, ("task06", "task 6"),
                    "validation_linear.mcap", "Validation, linear (validation_linear.mcap)", 6),
        flights_tab("validation", "jsbsim", CONTROLLERS, TASKS, TASK_NAMES, ("task06", "task 6"),
                    "validation_jsbsim.mcap", "Validation, JSBSim (validation_jsbsim.mcap)", 6),
        flights_tab("evaluation", "linear", LEARNED, SIGNALS, [f"signal {s}" for s in SIGNALS],
                    ("3211", "signal 3211"), "evaluation.mcap", "Evaluation, best policies (evaluation.mcap)", 4)]

RUNS = ("run0", "run1")
#: (the stages' name, the topics' name of the strategy: its label's, label, colors of run0 and run1)
STRATS = (("hrl", "hrl", "HRL", (BLUE, "#a0cbe8")), ("hrl_options", "hrl_options", "HRL+options", (ORANGE, "#ffbe7d")),
          ("hybrid", "hybrid_hrl", "hybrid HRL", (BROWN, "#d7b5a6")),
          ("hybrid_options", "hybrid_hrl_options", "hybrid HRL+options", (PURPLE, "#d4a6c8")))
learn = []
for layer in ("h_gamma", "gamma_q", "q_delta_e"):
    learn.append(plot(f"{layer}: evaluation score (Eq. 10) [%] per evaluation point, one line per stage",
                      [(f'/event{{kind=="evaluation"}}{{stage=="{s}/{layer}/{r}"}}.score', f"{lab} {r}", cols[i])
                       for s, _t, lab, cols in STRATS for i, r in enumerate(RUNS)], legend=True))
LAYER_COLORS = {"q_delta_e": ("#59a14f", "#8cd17d"), "gamma_q": ("#e15759", "#ff9d9a"),
                "h_gamma": ("#b07aa1", "#d4a6c8")}
for s, t, lab, _ in STRATS:
    learn.append(plot(f"training episode return per stage ({lab})",
                      [(f'/training/linear/{t}/{layer}/episodes{{stage=="{s}/{layer}/{r}"}}.return', f"{layer} {r}",
                        LAYER_COLORS[layer][i])
                       for layer in ("q_delta_e", "gamma_q", "h_gamma") for i, r in enumerate(RUNS)], legend=True))
ev = table("run.mcap: run events (stage start/done, evaluations)", "/event")
ctx = raw("replay context (plant, layers, action tables)", "/context")
learn_layout = split(split(stack(learn[:3]), stack(learn[3:]), "row", 55), split(ev, ctx, "row", 60), "column", 72)
tabs.append({"title": "Learning (run.mcap)", "layout": learn_layout})


def layout() -> dict:
    tab = "Tab!f16rl00"
    cfg[tab] = {"activeTabIdx": 0, "tabs": tabs}
    return {"configById": cfg, "globalVariables": {}, "userNodes": {}, "linkedGlobalVariables": [],
            "playbackConfig": {"speed": 1, "messageOrder": "receiveTime"}, "layout": tab}


def text() -> str:
    return json.dumps(layout(), indent=1)


if __name__ == "__main__":
    OUT.write_text(text())
    print(f"{OUT}: {len(cfg)} panels")
