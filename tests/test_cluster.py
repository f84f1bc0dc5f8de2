"""annulus.cluster.connect: a bad Dask scheduler address is an InputError within the connect
timeout (the rendered drop on a LocalCluster: tests/test_cli_drop.py)."""

import time

import pytest

from annulus.errors import InputError

pytest.importorskip("distributed")


def test_bad_address_is_an_input_error_within_the_timeout():
    from annulus.cluster import connect

    t0 = time.perf_counter()
    with pytest.raises(InputError, match="--scheduler: cannot connect"):
        connect("tcp://127.0.0.1:9", timeout_s=2.0)
    with pytest.raises(InputError, match="--scheduler: cannot connect"):
        connect("not an address", timeout_s=2.0)
    assert time.perf_counter() - t0 < 12

