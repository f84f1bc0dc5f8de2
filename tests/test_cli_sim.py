"""annulus-sim prints the simulated drop as CSV at 10-ms steps; bad input is exit 2."""

import io

import numpy as np
import pandas as pd
import pytest

from annulus.cli.sim import COLUMNS, main


def _run(capsys, *args):
    rc = main(list(args))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_prints_release_to_net(capsys):
    rc, out, _ = _run(capsys, "--model", "model1", "--roll-rps", "1.3", "--cdyn", "-0.15")
    assert rc == 0
    df = pd.read_csv(io.StringIO(out))
    assert list(df.columns) == COLUMNS
    assert np.allclose(np.diff(df.t_s), 0.01)
    assert df.z_ft.iloc[0] == 466.0 and df.z_ft.iloc[-1] == pytest.approx(7.0, abs=0.7)
    assert df.alpha_t_deg.iloc[0] == pytest.approx(4.0)
    assert df.p_rps.iloc[-1] == pytest.approx(1.3, abs=1e-6)


def test_effect_params_and_alpha0(capsys):
    rc, out, _ = _run(capsys, "--model", "model3", "--roll-rps", "1.32", "--cdyn", "-0.1",
                      "--alpha0-deg", "6", "--effect", "roll_decay", "--effect-param",
                      "fraction=0.2")
    df = pd.read_csv(io.StringIO(out))
    assert rc == 0 and df.alpha_t_deg.iloc[0] == pytest.approx(6.0)
    assert df.p_rps.iloc[-1] == pytest.approx(1.32 * 0.8, abs=0.01)


@pytest.mark.parametrize("args,msg", [
    (["--model", "nope", "--roll-rps", "1", "--cdyn", "0"], "unknown model"),
    (["--model", "model3", "--roll-rps", "1"], "required"),
    (["--model", "model3", "--roll-rps", "x", "--cdyn", "0"], "invalid float"),
    (["--model", "model3", "--roll-rps", "nan", "--cdyn", "0"], "must be finite"),
    (["--model", "model3", "--roll-rps", "1", "--cdyn", "0", "--effect", "magnus",
      "--effect-param", "cmpa"], "KEY=VALUE"),
    (["--model", "model3", "--roll-rps", "1", "--cdyn", "0", "--effect", "bogus"],
     "invalid choice"),
])
def test_bad_arguments_are_one_line_exit_2(capsys, args, msg):
    rc, out, err = _run(capsys, *args)
    assert rc == 2 and out == ""
    assert msg in err and err.count("\n") == 1 and "Traceback" not in err
