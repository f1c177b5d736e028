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


def _strict_loads(text: str):
    """json.loads refusing NaN and Infinity (which Python's parser accepts by default)."""

    def refuse(name: str):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def _pointer(doc, pointer: str):
    for token in pointer.split("/")[1:]:
        token = token.replace("~1", "/").replace("~0", "~")
        doc = doc[int(token)] if isinstance(doc, list) else doc[token]
    return doc


@pytest.mark.parametrize("angle", ["0", "180"], ids=["upright", "hanging"])
def test_the_rest_angles_at_the_balance_point_report_a_nut_without_lever(capsys, angle):
    code, out, err = run(
        capsys,
        "--angle",
        angle,
        "--electrical",
        "quasi_static",
        "--controller",
        "config/controllers.yaml",
    )
    assert code == 0, err
    assert f"phi = {angle} deg, a = 0.0920 m (balance" in out
    assert f"at {angle} deg the nut has no lever on the link" in out
    assert "root locus (figure 3-2): both poles at s = 0 for every k_p" in out
    pd_rows = [line for line in out.splitlines() if line.startswith("derivative on")]
    assert len(pd_rows) == 2  # the PD's two readings: both poles at the origin, no response
    for row in pd_rows:
        cells = [c.strip() for c in row.split("|")]
        assert cells[1] == "0, 0" and cells[3] == "inf"
        assert cells[-1] == "NOT met (no response: phi does not move)"
    assert "phi/tau  = 1 / (0.16 s^2)" in out  # m l^2 phi'' = tau: no gravity term
    # the FL loop of the report's model (no hard stop in it): the micro pair is the
    # error dynamics' -50, -50, as at any angle
    assert "beyond the emulator's hard stops at 10/170 deg" in out
    (continuous,) = [ln for ln in out.splitlines() if ln.startswith("quasi_static | continuous")]
    assert continuous.split("|")[2].strip() == "-20, -20, -50, -50"


def test_json_to_stdout_is_strict_json_alone(capsys):
    code, out, err = run(
        capsys,
        "--angle",
        "180",
        "--electrical",
        "quasi_static",
        "--controller",
        "config/controllers.yaml",
        "--json",
        "-",
    )
    assert code == 0, err
    data = _strict_loads(out)  # stdout is one JSON document and nothing else
    pd = data["chapter3"]["section_3_2"]["measurement"]
    assert pd["response"] == "no response" and pd["settling_time"] is None
    assert data["chapter3"]["root_locus"]["nut_has_lever"] is False
    nf = data["non_finite"]
    assert nf["/chapter3/section_3_2/measurement/settling_time"] == "inf"
    assert nf["/chapter3/section_3_2/measurement/overshoot"] == "nan"
    assert "-inf" in nf.values()  # a lower gain margin that does not exist
    assert all(_pointer(data, p) is None for p in nf)
    assert "RFC 6901" in data["non_finite_note"]


def test_the_simplified_models_header_names_no_electrics(capsys):
    code, out, _ = run(
        capsys,
        "--model",
        "simplified",
        "--electrical",
        "inductive",
        "--controller",
        "config/controllers.yaml",
    )
    assert code == 0
    header = out.splitlines()[0]
    assert header == (
        "mm_arm linear: m = 1 kg, phi = 60 deg, a = 0.0920 m (simplified model, eq. 3-1, no "
        "electrics; section 2-5 and the FL loop on the full model: inductive)"
    )


def test_the_report_figures_refuse_the_options_of_an_operating_point(capsys, tmp_path):
    code, out, err = run(
        capsys, "--figures", "report", "--mass", "2", "--angle", "90", "-o", str(tmp_path)
    )
    assert code == 2 and out == ""
    assert "--mass, --angle do not apply to it" in err and "--plots DIR" in err
    assert not any(tmp_path.iterdir())
