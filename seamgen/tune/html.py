"""DIR/study.html: the study's optimisation history, parameter importances (PED-ANOVA, no
scikit-learn needed) and parallel coordinates (optuna.visualization, plotly), then a table
of every trial. Self-contained: plotly.js is inlined once, so the page works offline."""

from __future__ import annotations

import html
import warnings


def _figures(study) -> list[tuple[str, object]]:
    """(title, figure or the reason there is none) for each plot."""
    from optuna.importance import PedAnovaImportanceEvaluator
    from optuna.visualization import (
        plot_optimization_history,
        plot_parallel_coordinate,
        plot_param_importances,
    )

    plots = (("Optimisation history", lambda: plot_optimization_history(study)),
             ("Parameter importances", lambda: plot_param_importances(study, evaluator=PedAnovaImportanceEvaluator())),
             ("Parallel coordinates", lambda: plot_parallel_coordinate(study)))
    out = []
    for title, make in plots:
        try:
            with warnings.catch_warnings():  # "too few trials: importances equal" is what the plot shows
                warnings.simplefilter("ignore")
                out.append((title, make()))
        except Exception as e:  # too few complete trials, no variance: say so instead of failing the study
            out.append((title, f"not available: {type(e).__name__}: {e}"))
    return out


def _cell(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return html.escape("" if v is None else str(v))


def study_html(study, best) -> str:
    parts, js = [], True
    for title, fig in _figures(study):
        parts.append(f"<h2>{html.escape(title)}</h2>")
        if isinstance(fig, str):
            parts.append(f"<p class=\"missing\">{html.escape(fig)}</p>")
        else:
            parts.append(fig.to_html(full_html=False, include_plotlyjs=js))
            js = False
    names = sorted({k for t in study.trials for k in t.params})
    attrs = ("gate_step", "gate_wall_s", "train_wall_s", "steps", "q", "worker")
    head = "".join(f"<th>{html.escape(x)}</th>" for x in ("trial", "state", "J s", *names, *attrs))
    rows = []
    for t in study.trials:
        mark = " style=\"font-weight:bold\"" if best is not None and t.number == best.number else ""
        tag = " (default)" if t.user_attrs.get("default") else ""
        cells = [f"{t.number}{tag}", t.state.name, t.value, *(t.params.get(n) for n in names),
                 *(t.user_attrs.get(a) for a in attrs)]
        rows.append(f"<tr{mark}>" + "".join(f"<td>{_cell(c)}</td>" for c in cells) + "</tr>")
    summary = (f"best: trial {best.number}, J = {best.value:.3f} s" if best is not None else "no trial complete yet")
    return ("<!doctype html><html><head><meta charset=\"utf-8\">"
            f"<title>seamgen tune: {html.escape(study.study_name)}</title>"
            "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}"
            "td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}</style></head><body>"
            f"<h1>seamgen tune: study {html.escape(study.study_name)}</h1>"
            f"<p>{len(study.trials)} trials; {html.escape(summary)}. J: wall seconds of training to the first "
            "evaluation that passes the gates plus the quality term (docs/tune.md).</p>"
            + "".join(parts) + f"<h2>Trials</h2><table><tr>{head}</tr>{''.join(rows)}</table></body></html>\n")
