"""The dosing signal in every program format on the checked door_inner run: each format
writes the speed-proportional flow statements (KRL ANOUT ON/OFF, RAPID TriggSpeed, URScript
flow thread, CSV flow column + dosing.csv), the round trip is byte-identical, image().flows
holds one on and one off per seam pass at the right steps with the cell's factor, lead and
clamp; a constant-dosing cell writes the constant form; malformed dosing lines are errors
naming FILE:LINE."""

from __future__ import annotations

import dataclasses
import re

import pytest
from strategies import assert_flows

from seamgen.bead.model import Dosing
from seamgen.errors import ProgramError
from seamgen.program import csvout, krl, rapid, urscript
from seamgen.program.motionlist import Lin

MODULES = {"krl": krl, "rapid": rapid, "urscript": urscript, "csv": csvout}
LEAD = {"krl": True, "rapid": True, "urscript": False, "csv": True}  # URScript's thread cannot write early
FACTOR_TOL = {"krl": 5e-5, "rapid": 5e-6, "urscript": 5e-5, "csv": 5e-6}


@pytest.fixture(scope="module")
def door(door_motion):
    ml, _, wc = door_motion
    return ml, wc


def _files(fmt, ml):
    return MODULES[fmt].render(ml, name="SEAMGEN")


@pytest.mark.parametrize("fmt", sorted(MODULES))
def test_each_format_writes_the_cells_dosing(door, fmt):
    ml, wc = door
    d = Dosing.from_process(wc.cell.process)
    assert ml.dosing == d and d.mode == "speed_proportional" and d.factor == pytest.approx(4.0)
    assert all(sp.flow == (next(i for i, m in enumerate(sp.moves) if isinstance(m, Lin)), len(sp.moves) - 1)
               for sp in ml.seams)
    files = _files(fmt, ml)
    doc = MODULES[fmt].parse(files)
    assert MODULES[fmt].format(doc) == files  # byte for byte
    im = MODULES[fmt].image(doc)
    assert len(im.flows) == 2 * len(ml.seams) and [f.on for f in im.flows] == [True, False] * len(ml.seams)
    assert_flows(ml, im, lead=LEAD[fmt], factor_tol=FACTOR_TOL[fmt])
    on = im.flows[0]
    first_lin = next(k for k, s in enumerate(im.steps) if s.kind == "lin")
    assert on.step == first_lin and im.steps[on.step - 1].kind == "ptp"  # after the pre-point, before the approach
    assert im.steps[im.flows[1].step - 1].kind == "lin" and im.steps[im.flows[1].step].kind == "ptp"
    assert on.factor == pytest.approx(4.0, abs=FACTOR_TOL[fmt]) and on.maximum == 1.0 and on.minimum == 0.0
    assert on.lead_s == pytest.approx(0.03 if LEAD[fmt] else 0.0)


def test_the_written_statements(door):
    ml, _ = door
    k = krl.render(ml, "SEAMGEN")
    assert "\nANOUT ON SEAL_FLOW = 4.0000 * $VEL_ACT DELAY=-0.030 MINIMUM=0.000 MAXIMUM=1.000\n" in k["SEAM_SEAM1.src"]
    assert "\nANOUT OFF SEAL_FLOW\n" in k["SEAM_SEAM1.src"] and "\nSIGNAL SEAL_FLOW $ANOUT[1]\n" in k["SEAM_SEAM1.dat"]
    r = rapid.render(ml)["SEAMGEN.mod"]
    assert re.search(r"^    TriggSpeed SEAM1_FLOW_ON,0\\Start,0.0300,SEAL_FLOW,0.00400000;\n    TriggL SEAM1_P1,", r, re.M)
    assert re.search(r"^    TriggSpeed SEAM1_FLOW_OFF,0,0.0300,SEAL_FLOW,0;\n    TriggL \w+,V_SEAL_1,SEAM1_FLOW_OFF,fine",
                     r, re.M)
    u = urscript.render(ml)["SEAMGEN.script"]
    assert "\n      sig = 4.0000 * norm([vel[0], vel[1], vel[2]]) + 0.0000\n" in u
    assert "\n  SEAL_FLOW_h = run SEAL_FLOW()" in u and "\n  kill SEAL_FLOW_h" in u
    c = csvout.render(ml)
    assert c["dosing.csv"] == ("signal,output,mode,factor_per_mm_s,offset,lead_ms,minimum,maximum\n"
                               "SEAL_FLOW,1,speed_proportional,0.00400000,0.0000,30.0,0.000,1.000\n")
    rows = [r.split(",") for r in c["points.csv"].splitlines()]
    col = rows[0].index("flow_value")
    speed = rows[0].index("speed_mm_s")
    for row in rows[1:]:
        if row[col]:  # the signal at the programmed speed: 4 per m/s
            assert float(row[col]) == pytest.approx(min(4.0 * float(row[speed]) / 1000, 1.0), abs=1e-4)
    assert [row[col - 1] for row in rows[1:] if row[col - 1]] == ["on", "off"]


def test_rapid_with_dosing_passes_rapidchecker(door):
    from rapidchecker.cli import check_file

    ml, _ = door
    for mode in ("speed_proportional", "constant"):
        m2 = dataclasses.replace(ml, dosing=dataclasses.replace(ml.dosing, mode=mode))
        assert [str(e) for e in check_file(rapid.render(m2)["SEAMGEN.mod"])] == []


@pytest.mark.parametrize("fmt", sorted(MODULES))
def test_constant_dosing_writes_the_constant_form(door, fmt):
    ml, _ = door
    d = dataclasses.replace(ml.dosing, mode="constant")  # 4 /(m/s) x 0.1 m/s = 0.4
    m2 = dataclasses.replace(ml, dosing=d)
    files = _files(fmt, m2)
    text = "\n".join(files.values())
    want = {"krl": "\n$ANOUT[1]=0.4000  ;", "rapid": "\n    SetAO SEAL_FLOW,0.4000;\n",
            "urscript": "\n  set_standard_analog_out(0, 0.4000)  # SEAL_FLOW", "csv": "SEAL_FLOW,1,constant,"}[fmt]
    assert want in text and "ANOUT ON" not in text and "TriggSpeed" not in text and "thread" not in text
    doc = MODULES[fmt].parse(files)
    assert MODULES[fmt].format(doc) == files
    im = MODULES[fmt].image(doc)
    assert_flows(m2, im)
    assert im.flows[0].mode == "constant" and im.flows[0].offset == pytest.approx(0.4)


KRL_BAD = [  # (replacement of the ANOUT ON line, message part)
    ("ANOUT ON SEAL_FLOW = * $VEL_ACT DELAY=-0.030", "syntax"),
    ("ANOUT ON SEAL_FLOW = 4.0000 * $VEL_ACT DELAY=-0.030 MINIMUM=0.000 MAXIMUM=1.500", "MAXIMUM=1.5 outside"),
    ("ANOUT ON SEAL_FLOW = 4.0000 * $VEL_ACT MINIMUM=0.800 MAXIMUM=0.200", "must be below"),
    ("ANOUT ON SEAL_FLOW = 4.0000 * $OV_PRO", "$VEL_ACT"),
    ("ANOUT ON OTHER_FLOW = 4.0000 * $VEL_ACT", "not declared"),
    ("ANOUT ON SEAL_FLOW = 4.0.0 * $VEL_ACT", "number"),
    ("$ANOUT[1]=1.7", "-1.0 .. 1.0"),
    ("$ANOUT[40]=0.5", "1..32"),
]


@pytest.mark.parametrize("new,msg", KRL_BAD, ids=[b[1] for b in KRL_BAD])
def test_malformed_anout_names_its_line(door, new, msg):
    ml, _ = door
    files = krl.render(ml, "SEAMGEN")
    lines = files["SEAM_SEAM1.src"].split("\n")
    i = next(i for i, ln in enumerate(lines) if ln.startswith("ANOUT ON"))
    lines[i] = new
    files["SEAM_SEAM1.src"] = "\n".join(lines)
    with pytest.raises(ProgramError) as e:
        krl.image(krl.parse(files))
    assert e.value.where == f"SEAM_SEAM1.src:{i + 1}" and "\n" not in str(e.value)
    assert msg in e.value.message or (msg == "syntax" and "unexpected" in e.value.message), str(e.value)


def test_malformed_dosing_in_the_other_formats(door):
    ml, _ = door
    # RAPID: a TriggSpeed with a distance, and one on an output without its flow-signal comment
    text = rapid.render(ml)["SEAMGEN.mod"]
    n = next(i for i, ln in enumerate(text.splitlines()) if "TriggSpeed SEAM1_FLOW_ON" in ln) + 1
    for old, new, msg in ((",0\\Start,", ",5\\Start,", "distance 0"), (",SEAL_FLOW,0.004", ",aoOther,0.004", "flow signal"),
                          (",0.00400000;", ",-0.004;", ">= 0")):
        bad = text.replace(old, new, 1)
        with pytest.raises(ProgramError) as e:
            rapid.parse({"SEAMGEN.mod": bad})
        assert e.value.where == f"SEAMGEN.mod:{n}" and msg in e.value.message, str(e.value)
    # URScript: the thread's law edited, a kill without zeroing the output
    text = urscript.render(ml)["SEAMGEN.script"]
    rows = text.splitlines()
    k = next(i for i, ln in enumerate(rows) if ln.strip().startswith("sig = 4.0000"))
    bad = text.replace("norm([vel[0], vel[1], vel[2]])", "norm([vel[0], vel[1], vel[3]])")
    with pytest.raises(ProgramError) as e:
        urscript.parse({"SEAMGEN.script": bad})
    assert e.value.where == f"SEAMGEN.script:{k + 1}" and "TCP speed" in e.value.message
    j = next(i for i, ln in enumerate(rows) if ln.strip().startswith("kill "))
    bad = "\n".join(rows[:j + 1] + rows[j + 2:]) + "\n"
    with pytest.raises(ProgramError) as e:
        urscript.parse({"SEAMGEN.script": bad})
    assert e.value.where == f"SEAMGEN.script:{j + 1}" and "set_standard_analog_out(n, 0)" in e.value.message
    # CSV: a clamp out of range in dosing.csv, a flow marker without dosing.csv
    files = csvout.render(ml)
    with pytest.raises(ProgramError) as e:
        csvout.parse({**files, "dosing.csv": files["dosing.csv"].replace(",1.000\n", ",1.500\n")})
    assert e.value.where == "dosing.csv:2" and "clamp" in e.value.message
    files.pop("dosing.csv")
    with pytest.raises(ProgramError) as e:
        csvout.image(csvout.parse(files))
    on_line = next(i for i, ln in enumerate(files["points.csv"].splitlines()) if ",on," in ln or ln.endswith(",on,0.4000"))
    assert e.value.where == f"points.csv:{on_line + 1}" and "dosing.csv" in e.value.message


def test_a_motion_list_without_dosing_writes_none(door):
    ml, _ = door
    m2 = dataclasses.replace(ml, dosing=None)
    for fmt, mod in MODULES.items():
        files = _files(fmt, m2)
        text = "\n".join(files.values())
        assert "ANOUT" not in text and "TriggSpeed" not in text and "SEAL_FLOW" not in text, fmt
        assert mod.image(mod.parse(files)).flows == ()
