"""Every program of the project speaks alike on an error (models/entry_point.py): one line
``<prog>: error: <message>`` on stderr, exit status 2, never a traceback for a TwinrigError;
``<prog>`` is what the user typed (the parser's ``prog``).

- the entry points are found, not listed by hand: every file with ``if __name__ ==
  "__main__":`` under the project's packages, bench/ and scenes/ is either a module entry point
  of :data:`MODULES` (each tried here with bad input and with a usage error) or a script whose
  main block goes through ``run_script``;
- the rule itself (:func:`models.entry_point.run_program`): each kind of failure, its status
  and its one line.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

from models.entry_point import EXIT_ERROR, EXIT_INTERNAL, EXIT_INTERRUPTED, run_program
from models.errors import InfeasibleError, ParameterError

ROOT = Path(__file__).resolve().parent.parent
SEARCHED = ("models", "planners", "sim", "hw", "twinrig", "bench", "scenes")

#: module -> (prog, bad input that is a TwinrigError deep inside, what the message says).
#: ``NOPE`` stands for a path that does not exist.
MODULES: dict[str, tuple[str, list[str], str]] = {
    "twinrig.cli": ("twinrig", ["run", "belt", "--plan", "NOPE", "--out", "NOPE2"],
                    "does not exist"),
    "twinrig.commands_hw": ("python -m twinrig.commands_hw",
                            ["run", "belt", "--plan", "NOPE", "--out", "NOPE2"], "does not exist"),
    "hw.emulator": ("python -m hw.emulator", ["belt", "--port", "99999", "--insecure-loopback"],
                    "--port must be a whole number in 0–65535"),
    "hw.canopen_emulator": ("python -m hw.canopen_emulator", ["belt", "--bus", "canopen://foo"],
                            "no channel"),
    "hw.relay": ("python -m hw.relay", ["--to", "x"], "--to must be HOST:PORT, got 'x'"),
    "planners.plan": ("python -m planners.plan", ["--resave", "NOPE"], "does not exist"),
}


def _main_blocks() -> dict[str, ast.If]:
    """Every ``if __name__ == "__main__":`` block of the project, by file (relative path)."""
    out = {}
    for top in SEARCHED:
        for f in sorted((ROOT / top).rglob("*.py")):
            tree = ast.parse(f.read_text(encoding="utf-8"))
            for node in tree.body:
                if isinstance(node, ast.If) and "__name__" in ast.unparse(node.test) and \
                        "__main__" in ast.unparse(node.test):
                    out[str(f.relative_to(ROOT))] = node
    return out


def _module_name(rel: str) -> str:
    return rel.removesuffix(".py").replace("/", ".")


def _calls(node: ast.AST) -> set[str]:
    return {ast.unparse(n.func).split(".")[-1] for n in ast.walk(node) if isinstance(n, ast.Call)}


def test_every_entry_point_is_known_and_goes_through_the_rule():
    blocks = _main_blocks()
    assert len(blocks) >= len(MODULES), "the search found the entry points"
    unknown = []
    for rel, node in blocks.items():
        mod = _module_name(rel)
        if mod in MODULES:
            assert "main" in _calls(node), f"{rel}: its main block calls main()"
            src = (ROOT / rel).read_text(encoding="utf-8")
            assert "run_program(" in src, f"{rel}: main() ends through run_program"
        elif "run_script" not in _calls(node):
            unknown.append(rel)
    assert not unknown, (f"entry points that neither are in MODULES (tried with bad input "
                         f"here) nor end through models.entry_point.run_script: {unknown}")
    for mod in MODULES:
        assert mod.replace(".", "/") + ".py" in blocks, f"{mod} has a main block"
    # python -m twinrig is the console script's main (twinrig/__main__.py has no main block)
    assert "from twinrig.cli import main" in (ROOT / "twinrig/__main__.py").read_text()


def _bad_args(args: list[str], tmp_path: Path) -> list[str]:
    return [str(tmp_path / a.lower()) if a.startswith("NOPE") else a for a in args]


@pytest.mark.parametrize("module", list(MODULES))
def test_bad_input_is_one_line_naming_the_program(module, tmp_path, capsys):
    prog, args, said = MODULES[module]
    main = importlib.import_module(module).main
    rc = main(_bad_args(args, tmp_path))
    err = capsys.readouterr().err
    assert rc == EXIT_ERROR, err
    lines = err.splitlines()
    assert lines and lines[-1].startswith(f"{prog}: error: ") and said in lines[-1], err
    assert "Traceback" not in err
    assert not (tmp_path / "nope2").exists(), "bad input leaves nothing behind"


@pytest.mark.parametrize("module", list(MODULES))
def test_a_usage_error_ends_in_the_same_line(module, capsys):
    prog = MODULES[module][0]
    main = importlib.import_module(module).main
    with pytest.raises(SystemExit) as e:
        main(["--no-such-option-anywhere"])
    assert e.value.code == EXIT_ERROR
    last = capsys.readouterr().err.splitlines()[-1]
    assert last.startswith(f"{prog}: error: "), last


def test_a_module_run_with_dash_m_prints_the_same_line():
    """What the user sees from ``python -m hw.canopen_emulator`` in a process of its own."""
    r = subprocess.run([sys.executable, "-m", "hw.canopen_emulator", "belt", "--bus",
                        "canopen://foo"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == EXIT_ERROR, r.stderr
    assert r.stderr.splitlines() == [r.stderr.splitlines()[-1]], "one line"
    assert r.stderr.startswith("python -m hw.canopen_emulator: error: backend 'canopen://foo'")


def test_a_script_names_itself(monkeypatch, capsys):
    """A bench script with bad input: ``bench_loci.py: error: ...`` (its argparse prog)."""
    path = ROOT / "bench" / "bench_loci.py"
    spec = importlib.util.spec_from_file_location("bench_loci_under_test", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    monkeypatch.setattr(sys, "argv", [str(path), "--amax", "-1"])
    from models.entry_point import run_script
    assert run_script(str(path), mod.main) == EXIT_ERROR
    err = capsys.readouterr().err
    assert err.splitlines()[-1].startswith("bench_loci.py: error: ") and "-1" in err, err
    assert "Traceback" not in err


# ---------------------------------------------------------------------------- the rule
def _run(exc: BaseException, capsys, **kw) -> tuple[int, str]:
    def body() -> int:
        raise exc
    rc = run_program("prog x", body, **kw)
    return rc, capsys.readouterr().err


def test_a_twinrig_error_is_one_line_even_when_its_message_is_not(capsys):
    rc, err = _run(InfeasibleError("no solution at s = 0.1 m\n  hint: lower a_max"), capsys)
    assert rc == EXIT_ERROR
    assert err == "prog x: error: no solution at s = 0.1 m / hint: lower a_max\n"


def test_an_os_error_names_the_file(capsys):
    rc, err = _run(PermissionError(13, "Permission denied", "/ro/x.json"), capsys)
    assert rc == EXIT_ERROR and err == "prog x: error: '/ro/x.json' Permission denied\n"


def test_a_bug_is_an_internal_error_without_traceback_unless_asked(capsys, monkeypatch):
    monkeypatch.delenv("TWINRIG_DEBUG", raising=False)
    rc, err = _run(KeyError("k"), capsys)
    assert rc == EXIT_INTERNAL and err.startswith("prog x: internal error: KeyError: 'k'")
    assert "Traceback" not in err
    monkeypatch.setenv("TWINRIG_DEBUG", "1")
    rc, err = _run(KeyError("k"), capsys)
    assert rc == EXIT_INTERNAL and "Traceback" in err


def test_interrupt_exit_and_return_values(capsys):
    rc, err = _run(KeyboardInterrupt(), capsys)
    assert rc == EXIT_INTERRUPTED and err.strip() == "prog x: interrupted"
    assert run_program("p", lambda: None) == 0 and run_program("p", lambda: 1) == 1
    with pytest.raises(SystemExit):
        run_program("p", lambda: sys.exit(2))


def test_the_error_starts_a_fresh_line_after_a_progress_bar(capsys):
    rc, err = _run(ParameterError("x must be > 0 s, got -1"), capsys, fresh_line=lambda: "\n")
    assert rc == EXIT_ERROR and err == "\nprog x: error: x must be > 0 s, got -1\n"
