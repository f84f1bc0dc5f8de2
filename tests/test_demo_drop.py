"""The demo drop (drop 16 of the paper) and the README's main command."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from annulus.physics.observables import observables
from annulus.physics.sixdof import simulate
from annulus.synth.description import load_description

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "pipelines" / "drop16.toml"


def test_demo_description_is_package_data():
    from annulus.cli.demo import demo_description

    p = demo_description()
    assert "site-packages" in str(p) or p.parent.name == "demo"
    assert p.read_bytes() == DEMO.read_bytes()


def _alpha_line_hz(desc) -> float:
    ob = observables(simulate(desc.sim_params()))
    s = ob.t_s.to_numpy() >= 1.5
    t, a = ob.t_s.to_numpy()[s], ob.alpha_t_deg.to_numpy()[s]
    r = (a - np.polyval(np.polyfit(t, a, 3), t)) * np.hanning(len(a))
    f = np.fft.rfftfreq(8 * len(r), 1e-3)
    S = np.abs(np.fft.rfft(r, 8 * len(r)))
    band = (f > 0.1) & (f < 3.0)
    return f[band][np.argmax(S[band])], np.std(a - np.polyval(np.polyfit(t, a, 3), t))


def test_demo_is_drop16_as_the_paper_gives_it():
    d = load_description(DEMO)
    assert d.model.id == "model3" and d.roll_rps == 1.32 and d.Cdyn == -0.10


def test_demo_alpha_oscillates_at_about_0p3_cps():
    d = load_description(DEMO)
    f, amp = _alpha_line_hz(d)
    assert f == pytest.approx(0.3, abs=0.05)
    assert amp > 0.5  # degrees: visible in the paper's hand-read scatter
    # without its hidden effect the line is gone
    _, amp0 = _alpha_line_hz(replace(d, effect="none", effect_params=()))
    assert amp0 < 0.2 * amp


@pytest.mark.slow
def test_main_command_tracks_an_existing_render(tmp_path, capsys):
    from annulus.cli.demo import main
    from annulus.synth.drop import plan_drop, render_drop

    d = load_description(DEMO)
    render_drop(plan_drop(d, ["mitchel10", "milliken6"], (3.5, 5.5)), tmp_path, workers=2,
                progress=False)
    assert main(["--out", str(tmp_path), "--workers", "2"]) == 0
    cap = capsys.readouterr()
    assert "simulated alpha_t" in cap.out
    assert "this takes about" in cap.err.splitlines()[0]
    last = cap.out.rstrip().split("\n\n")[-1].splitlines()   # the verdict, last
    assert last[0] == "== drop16: verdict ==" and last[1].startswith("Cause: ")
    assert "C_dyn = " in last[1]
    table = (tmp_path / "results" / "tracks" / "mitchel10.csv").read_text().splitlines()
    assert table[0].startswith("frame,t_s,status,cx_px")
    assert sum(",ok," in line for line in table) >= 100
    assert (tmp_path / "results" / "report.md").is_file()
