"""bench_ddqn refuses bad overrides with a message naming them, before compiling anything."""

import pytest

from experiments import bench_ddqn


@pytest.mark.parametrize("argv, match", [(["--hidden", "a,b"], "--hidden"), (["--hidden", "0,8"], "--hidden"),
                                         (["--updates-per-iter", "0"], "updates_per_iter")])
def test_bad_overrides_fail_fast(argv, match):
    with pytest.raises(SystemExit, match=match):
        bench_ddqn.main(["--preset", "smoke", "--task", "MultiRoom-N2-S4"] + argv)
