"""The flight design's section of ``bench/RESULTS.md`` (``test_bench_flight.py``): its QP
time inside C beside the paper design's, measured in the same run, and the ``incoming``
scenario on the Qball-X4 against real time."""

from __future__ import annotations

from tables import target_table

#: The issue's targets: flight QP median <= 2x the paper's; incoming >= 100x real time.
QP_RATIO_LIMIT, REAL_TIME_LIMIT = 2.0, 100.0


def section(rs: list[dict]) -> list[str]:
    qp = {r["extra"]["design"]: r["extra"] for r in rs if r["name"].startswith("test_qp_inside")}
    loop = next((r["extra"] for r in rs if r["name"] == "test_incoming_on_the_qball"), None)
    if len(qp) < 2 or loop is None:
        return []
    ratio = qp["flight"]["inside_c_median_us"] / qp["paper"]["inside_c_median_us"]
    rtf = loop["real_time_factor"]
    lines = [
        "## The flight design beside the paper's",
        "",
        "Every QP of `deploy` (paper) and `qball` (flight: deploy on the Qball-X4 as it is)",
        "replayed in order, one solver per agent, timed inside C; same run.",
        "",
        "| design | QPs | median [us] | p99 [us] |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| {d} | {e['qps']} | {e['inside_c_median_us']} | {e['inside_c_p99_us']} |"
        for d, e in qp.items()
    ]
    lines += [
        "",
        *target_table(
            [
                (
                    "flight QP median vs paper's",
                    f"<= {QP_RATIO_LIMIT:g}x",
                    f"{ratio:.2f}x",
                    ratio <= QP_RATIO_LIMIT,
                ),
                (
                    "incoming on the Qball-X4, flight design",
                    f">= {REAL_TIME_LIMIT:g}x real time",
                    f"{rtf:.0f}x",
                    rtf >= REAL_TIME_LIMIT,
                ),
            ]
        ),
        "",
    ]
    return lines
