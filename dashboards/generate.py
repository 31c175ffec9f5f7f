#!/usr/bin/python3
"""Writes the Grafana dashboards (JSON model) of the TIF trust service.

The dashboards are generated so every panel follows the same rules: a unit on every panel,
$__rate_interval in every rate, and a datasource variable so they work with any Prometheus.
The committed JSON files are this script's output; the test suite checks they are current
(tests/integration/monitoring_test.py). Run after editing:

    /usr/bin/python3 dashboards/generate.py
"""
import json
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
DATASOURCE = {"type": "prometheus", "uid": "${datasource}"}


def target(expr, legend, ref):
    return {"datasource": DATASOURCE, "expr": expr, "legendFormat": legend, "refId": ref,
            "range": True}


def panel(panel_id, title, unit, exprs, x, y, w=12, h=8, kind="timeseries", description=""):
    """A panel; `exprs` is a list of (PromQL, legend)."""
    refs = "ABCDEFGH"
    p = {
        "id": panel_id,
        "type": kind,
        "title": title,
        "description": description,
        "datasource": DATASOURCE,
        "gridPos": {"x": x, "y": y, "w": w, "h": h},
        "fieldConfig": {"defaults": {"unit": unit}, "overrides": []},
        "targets": [target(e, l, refs[i]) for i, (e, l) in enumerate(exprs)],
    }
    if kind == "timeseries":
        p["options"] = {"legend": {"displayMode": "table", "placement": "bottom",
                                   "calcs": ["lastNotNull", "max"]},
                        "tooltip": {"mode": "multi"}}
    if kind == "bargauge":
        p["options"] = {"orientation": "horizontal", "displayMode": "basic",
                        "reduceOptions": {"calcs": ["lastNotNull"]}}
    return p


def variable(name, label, query):
    """A multi-value label variable whose "All" matches everything (use with =~)."""
    return {
        "name": name, "label": label, "type": "query", "datasource": DATASOURCE,
        "query": {"query": query, "refId": name}, "definition": query,
        "refresh": 2, "multi": True, "includeAll": True, "allValue": ".*",
        "current": {"selected": True, "text": ["All"], "value": ["$__all"]}, "sort": 1,
    }


def datasource_variable():
    return {"name": "datasource", "label": "Prometheus", "type": "datasource",
            "query": "prometheus", "current": {}, "hide": 0}


def dashboard(uid, title, description, panels, variables):
    return {
        "uid": uid, "title": title, "description": description, "tags": ["tif"],
        "schemaVersion": 38, "version": 1, "editable": True, "refresh": "10s",
        "time": {"from": "now-1h", "to": "now"}, "timezone": "utc",
        "templating": {"list": [datasource_variable()] + variables},
        "panels": panels,
    }


def service():
    m = 'grpc_service="tif.v1.TrustService", grpc_method=~"$method"'
    rate = "$__rate_interval"
    panels = [
        panel(1, "Requests per second by method", "reqps",
              [(f"sum by (grpc_method) (rate(grpc_server_handled_total{{{m}}}[{rate}]))",
                "{{grpc_method}}")], 0, 0),
        panel(2, "Error ratio by code", "percentunit",
              [(f'sum by (grpc_code) (rate(grpc_server_handled_total{{{m}, grpc_code!="OK"}}[{rate}]))'
                f" / ignoring(grpc_code) group_left() "
                f"sum(rate(grpc_server_handled_total{{{m}}}[{rate}]))", "{{grpc_code}}")],
              12, 0, description="Share of finished calls that ended with each non-OK code."),
        panel(3, "Unary call latency percentiles", "s",
              [(f"histogram_quantile({q}, sum by (le) "
                f"(rate(grpc_server_handling_seconds_bucket{{{m}, grpc_type=\"unary\"}}[{rate}])))",
                f"p{int(q * 100)}")
               for q in (0.5, 0.9, 0.99)], 0, 8,
              description="Unary calls only: a stream's handling time is its whole lifetime."),
        panel(4, "Per-frame scoring latency", "s",
              [(f"histogram_quantile({q}, sum by (le) (rate(tif_score_latency_seconds_bucket[{rate}])))",
                f"p{int(q * 100)}") for q in (0.5, 0.99)], 12, 8,
              description="Feature extraction, detector and recovery for one agent's frame."),
        panel(5, "Fitted detectors", "short", [("sum(tif_fitted_detectors)", "detectors")],
              0, 16, w=6, kind="stat"),
        panel(6, "Fit duration (p50, p99)", "s",
              [(f"histogram_quantile({q}, sum by (le) (rate(tif_fit_duration_seconds_bucket[{rate}])))",
                f"p{int(q * 100)}") for q in (0.5, 0.99)], 6, 16, w=9),
        panel(7, "Rejected credentials", "reqps",
              [(f"sum by (code) (rate(tif_auth_failures_total[{rate}]))", "{{code}}")], 15, 16, w=9,
              description="Calls refused for a missing, unknown or out-of-scope bearer token."),
        panel(8, "Calls started per second", "reqps",
              [(f"sum by (grpc_type) (rate(grpc_server_started_total{{{m}}}[{rate}]))",
                "{{grpc_type}}")], 0, 24),
        panel(9, "REST requests per second by route and status", "reqps",
              [(f"sum by (route, code) (rate(tif_http_requests_total[{rate}]))",
                "{{route}} {{code}}")], 12, 24),
        panel(10, "REST latency p99 by route", "s",
              [(f"histogram_quantile(0.99, sum by (le, route) "
                f"(rate(tif_http_request_duration_seconds_bucket[{rate}])))", "{{route}}")], 0, 32),
    ]
    return dashboard("tif-service", "TIF trust service: health",
                     "Traffic, errors and latency of the trust service's gRPC API.", panels,
                     [variable("method", "Method",
                               'label_values(grpc_server_handled_total{grpc_service="tif.v1.TrustService"}, grpc_method)')])


def trust():
    s = 'swarm=~"$swarm"'
    rate = "$__rate_interval"
    panels = [
        panel(1, "Messages scored per second by decision", "short",
              [(f"sum by (decision) (rate(tif_messages_scored_total{{{s}}}[{rate}]))",
                "{{decision}}")], 0, 0, description="Peer messages per second, trusted or not."),
        panel(2, "Untrusted share per swarm", "percentunit",
              [(f'sum by (swarm) (rate(tif_messages_scored_total{{{s}, decision="untrusted"}}[{rate}]))'
                f" / sum by (swarm) (rate(tif_messages_scored_total{{{s}}}[{rate}]))", "{{swarm}}")],
              12, 0),
        panel(3, "Recoveries per second by method", "short",
              [(f"sum by (method) (rate(tif_recoveries_total{{{s}}}[{rate}]))", "{{method}}")],
              0, 8),
        panel(4, "Messages per second by swarm", "short",
              [(f"sum by (swarm) (rate(tif_messages_scored_total{{{s}}}[{rate}]))", "{{swarm}}")],
              12, 8),
        panel(5, "Condition scale: gate widening for changed conditions", "short",
              [(f"sum by (swarm) (rate(tif_condition_scale_sum{{{s}}}[{rate}]))"
                f" / sum by (swarm) (rate(tif_condition_scale_count{{{s}}}[{rate}]))",
                "{{swarm}}")], 0, 16,
              description="Mean over scored frames; 1 in the baseline's conditions. Above 1 the "
                          "detectors saw most links' residuals grow together (noisier sensors, "
                          "faster flight) and widened their gates, up to the spec's bound."),
    ]
    return dashboard("tif-trust", "TIF trust service: trust decisions",
                     "What the filter decides: trusted and untrusted messages and recoveries, "
                     "per swarm.", panels,
                     [variable("swarm", "Swarm", "label_values(tif_messages_scored_total, swarm)")])


def evaluation():
    sel = ('job="tif_eval", type=~"$type", process=~"$process", detector=~"$detector", '
           'configuration=~"$configuration", recovery=~"$recovery"')
    panels = [
        panel(1, "Formation error by compromise type and arm", "lengthm",
              [(f"avg by (type, arm) (tif_eval_formation_error_meters{{{sel}}})", "{{type}} {{arm}}")],
              0, 0, w=24, h=10, kind="bargauge",
              description="Mean formation error over a scenario's episodes, averaged over the "
                          "selected scenarios."),
        panel(2, "Improvement over no filter by type and arm", "percentunit",
              [(f'avg by (type, arm) (tif_eval_improvement_ratio{{{sel}, arm=~"tif|oracle|kalman|median_gate"}})',
                "{{type}} {{arm}}")], 0, 10, h=10, kind="bargauge"),
        panel(3, "Detection F1 by scenario", "percentunit",
              [(f'tif_eval_detection_f1{{{sel}, arm="tif"}}',
                "{{type}} {{rate}} {{process}} {{configuration}} {{recovery}}")], 12, 10, h=10,
              kind="bargauge"),
        panel(4, "TIF's share of the oracle's improvement", "percentunit",
              [(f"avg by (type) (tif_eval_oracle_share{{{sel}}})", "{{type}}")], 0, 20,
              kind="bargauge"),
        panel(5, "False-positive rate on the clean channel", "percentunit",
              [(f'avg by (configuration) (tif_eval_detection_false_positive_rate{{{sel}, arm="tif_clean"}})',
                "{{configuration}}")], 12, 20, kind="bargauge"),
        panel(7, "Formation error by scenario and arm", "lengthm",
              [(f"tif_eval_formation_error_meters{{{sel}}}",
                "{{type}} {{rate}} {{process}} {{configuration}} {{recovery}}: {{arm}}")],
              6, 28, w=18, h=12, kind="bargauge",
              description="One bar per scenario and arm; narrow it with the variables."),
        panel(6, "Scenarios with results", "short",
              [(f'count(tif_eval_formation_error_meters{{{sel}, arm="tif"}})', "scenarios")],
              0, 28, w=6, kind="stat"),
    ]
    variables = [variable(v, v.capitalize(), f'label_values(tif_eval_formation_error_meters{{job="tif_eval"}}, {v})')
                 for v in ("type", "process", "detector", "configuration", "recovery")]
    return dashboard("tif-evaluation", "TIF evaluation results",
                     "Per-scenario results pushed by tif-client (Pushgateway job tif_eval).",
                     panels, variables)


def main():
    check = "--check" in sys.argv
    stale = []
    for name, model in (("tif-service.json", service()), ("tif-trust.json", trust()),
                        ("tif-evaluation.json", evaluation())):
        text = json.dumps(model, indent=2, sort_keys=True) + "\n"
        path = os.path.join(HERE, name)
        if check:
            with open(path) as f:
                if f.read() != text:
                    stale.append(name)
        else:
            with open(path, "w") as f:
                f.write(text)
    if stale:
        print("stale dashboards (run dashboards/generate.py): " + ", ".join(stale), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
