"""The package's layers point one way: `import sb3_vlog` loads no runner, and the registry loads no algorithm."""

import subprocess
import sys


def loaded_modules(statement: str) -> set[str]:
    code = f"import sys; {statement}; print('\\n'.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    return {line for line in out.splitlines() if line.startswith("sb3_vlog")}


def test_import_sb3_vlog_loads_no_runner_study_or_command() -> None:
    loaded = loaded_modules("import sb3_vlog")
    assert "sb3_vlog.vlog" in loaded and "sb3_vlog.registry" in loaded
    for upper in ("sb3_vlog.experiments", "sb3_vlog.tune", "sb3_vlog.offline", "sb3_vlog.commands"):
        assert not any(m == upper or m.startswith(upper + ".") for m in loaded), upper


def test_every_method_is_registered_by_its_own_package() -> None:
    from sb3_vlog import VLOGDQN, BaselineDQN, OracleDQN
    from sb3_vlog.registry import get_method, method_names

    assert {"vlog", "vlog-no-oracle", "baseline", "oracle", "suphx", "opd", "vlog-qrdqn"} <= set(method_names())
    assert get_method("vlog").algo_class is VLOGDQN and get_method("vlog-no-oracle").policy_kwargs
    assert get_method("baseline").algo_class is BaselineDQN and get_method("oracle").algo_class is OracleDQN


def test_the_old_registry_module_still_works() -> None:
    from sb3_vlog.experiments.algos import get_method, parse_assignments
    from sb3_vlog.registry import get_method as new_get_method

    assert get_method is new_get_method
    assert parse_assignments(["a.b=1"]) == {"a": {"b": 1}}


def test_the_command_prints_its_version() -> None:
    from sb3_vlog.version import __version__

    out = subprocess.run([sys.executable, "-m", "sb3_vlog.commands", "--version"], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == f"sb3-vlog {__version__}"
