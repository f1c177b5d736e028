"""``mm_arm linear``: the table, the JSON, the figures, and bad input (in-process)."""

from __future__ import annotations

import json

import pytest

from mm_control import cli


def run(capsys, *args: str) -> tuple[int, str, str]:
    code = cli.main(["linear", *args])
    out, err = capsys.readouterr()
    return code, out, err


def test_the_table_and_the_json(capsys, tmp_path):
    out_json = tmp_path / "lin.json"
    code, out, _ = run(
        capsys,
        "--electrical",
        "quasi_static",
        "--controller",
        "config/report_chapter5.yaml",
        "--json",
        str(out_json),
    )
    assert code == 0
    for words in (
        "== Equilibrium: m = 1 kg, phi = 60 deg, a = 0.0920 m (balance",
        "full, quasi_static, nut free (V_M held, back-drivable) | 0.1547",
        "marginally stable (DISAGREES)",
        "derivative on phi       | -4.172, -16.58",
        "NOT met (overshoot 9.9 % > 5 %)",
        "P=1 N=-1 Z=0",
        "micro | 49 / 14 / 1",
        "real time",
    ):
        assert words in out, words
    data = json.loads(out_json.read_text())
    assert data["operating_point"]["balance_point"] == pytest.approx(0.09202, abs=1e-5)
    assert data["chapter3"]["section_3_2"]["measurement"]["meets_claim"] is True
    (fl,) = data["feedback_linearization"]
    assert fl["error_dynamics"]["micro"]["c0"] == 63.0
    assert {loop["kind"] for loop in fl["loops"]} == {"continuous", "lockstep", "real time"}
    assert len(fl["mismatch"]) == 9


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--mass", "3"], "payload m = 3 kg is outside the payload range 0.35..2 kg"),
        (["--angle", "170"], "link angle phi = 170 deg is outside the link range 30..150 deg"),
        (["--nut", "0.3"], "nut position a = 0.3 m is outside the nut travel"),
        (["--nut", "0.15"], "nut position a = 0.1500 m has no equilibrium at phi = 60 deg"),
        (["--nut", "half"], "--nut 'half' is neither a position in m nor 'balance'"),
        (["--controller", "nowhere.yaml"], "controller file 'nowhere.yaml' not found"),
    ],
)
def test_bad_input_exits_2_naming_it(capsys, args, words):
    code, out, err = run(capsys, *args)
    assert code == 2 and words in err and out == ""


def test_a_rest_angle_off_balance_is_an_equilibrium(capsys):
    code, out, _ = run(capsys, "--nut", "0.15", "--angle", "0", "--electrical", "inductive")
    assert code == 0
    assert "(upright; a* = 0.0920 m)" in out and "asymptotically stable (agrees)" in out
    assert "not analysed" in out


def test_the_plots_and_the_report_figures(capsys, tmp_path):
    code, _, _ = run(
        capsys,
        "--electrical",
        "quasi_static",
        "--controller",
        "config/controllers.yaml",
        "--plots",
        str(tmp_path / "op"),
    )
    assert code == 0
    names = sorted(p.name for p in (tmp_path / "op").glob("*.png"))
    assert names == [
        "equilibria.png",
        "fl_frequency_controllers.png",
        "fl_loop_controllers.png",
        "root_locus.png",
    ]
    code, _, _ = run(capsys, "--figures", "report", "-o", str(tmp_path / "report"))
    assert code == 0
    pngs = sorted((tmp_path / "report").glob("*.png"))
    assert [p.name.split("_")[1] + "-" + p.name.split("_")[2] for p in pngs] == [
        "3-10",
        "3-11",
        "3-16",
        "3-19",
        "3-2",
        "3-3",
        "3-4",
    ]
    assert all(p.stat().st_size > 20_000 for p in pngs)
