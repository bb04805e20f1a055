"""Fixtures shared by the test modules (the planar arm's map itself is in planar_arm.py,
importable as a module by the tests that build their own models from it).

Long tests carry the ``slow`` marker: the default run (the README's test command, as CI
runs it) includes them; ``python -m pytest -m "not slow"`` is the fast run while working.

The C++ programs that tests run (tests/cpp: probes of the C++ API, the bit checks of the
evaluation, the control-loop example) are the targets of one CMake project, built once per
session by the ``cpp_build`` fixture: in the background from the end of the collection on,
while the Python tests run, and under a file lock, so that pytest-xdist's workers (the
README's ``-n auto``) build it once between them. The modules that run such programs go
last, so that the build has the whole Python run to finish in.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from planar_arm import arm
from psom import PSOM

ROOT = Path(__file__).resolve().parents[1]

# One BLAS thread per test process. The tests' matrices are small (at most a few hundred
# rows), where more threads gain nothing, and OpenBLAS's spinning threads lose badly once the
# cores are busy, as they are with pytest-xdist's workers (the README's -n auto) or a loaded
# machine: on 2 busy cores a 216x216 lu_factor took 124 ms with 2 threads and 1.6 ms with
# one, and the scikit-learn check that fits PSOMRegressorCV on iris 26.7 s against 1.2 s.
# No test compares BLAS results across thread counts bit for bit, and psom's own threads
# (its C++ core's workers) are not BLAS's.
try:
    from threadpoolctl import threadpool_limits
except ImportError:  # pragma: no cover - threadpoolctl comes with scikit-learn (the all extra)
    pass
else:
    threadpool_limits(1, user_api="blas")


@pytest.fixture(scope="module")
def arm_model():
    """The planar arm as a 4x4 Chebyshev PSOM over (q1, q2, x, y), q1 in [0, 1.5] and q2
    in [0.3, 2] (one per test module: tests that adapt it change only their module's)."""
    return PSOM.from_function(arm, [(0.0, 1.5), (0.3, 2.0)], (4, 4), spacing="chebyshev",
                              names=["q1", "q2", "x", "y"])


# ---------------------------------------------------------------------- the C++ test programs
def cxx_compiler() -> str | None:
    """The C++ compiler the tests build with: $CXX, else c++, g++ or clang++ on PATH."""
    for name in (os.environ.get("CXX"), "c++", "g++", "clang++"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def build_tool(name: str) -> str | None:
    """cmake or ninja: on PATH, or beside this Python (a venv's, from the test extra)."""
    return shutil.which(name) or shutil.which(name, path=str(Path(sys.executable).parent))


class CppBuild:
    """tests/cpp/CMakeLists.txt configured and built once (see the module's docstring).

    The build folder is build/tests-cpp/<key> in the checkout, the key a hash of the
    compiler (its path and ``--version``), cmake, the generator and the headers' folder: a
    later run with the same tools rebuilds only what changed (Ninja tracks every header a
    program includes); another compiler gets a folder of its own.
    """

    def __init__(self) -> None:
        self.cxx, self.cmake, self.ninja = cxx_compiler(), build_tool("cmake"), build_tool("ninja")
        self.missing = [what for what, tool in (("a C++17 compiler (set CXX)", self.cxx),
                                                ("cmake (the test extra)", self.cmake))
                        if tool is None]
        self._thread: threading.Thread | None = None
        self._failed: str | None = None
        self._lock = threading.Lock()
        self._proc: subprocess.Popen | None = None
        self._stopping = False
        self._folder: Path | None = None

    def folder(self) -> Path:
        if self._folder is None:
            self._folder = self._key_folder()
        return self._folder

    def _key_folder(self) -> Path:
        import psom

        version = subprocess.run([self.cxx, "--version"], capture_output=True, text=True).stdout
        key = "\n".join([self.cxx, version, self.cmake, str(self.ninja), psom.get_include()])
        digest = hashlib.sha256(key.encode()).hexdigest()[:16]
        return ROOT / "build" / "tests-cpp" / digest

    def _run(self, *targets: str) -> subprocess.CompletedProcess:
        import psom
        from filelock import FileLock

        build = self.folder()
        build.mkdir(parents=True, exist_ok=True)
        generator = ["-G", "Ninja", f"-DCMAKE_MAKE_PROGRAM={self.ninja}"] if self.ninja else []
        configure = [self.cmake, "-S", str(ROOT / "tests" / "cpp"), "-B", str(build),
                     f"-DCMAKE_CXX_COMPILER={self.cxx}", f"-DPSOM_INCLUDE={psom.get_include()}",
                     f"-DPSOM_EXAMPLE_DIR={ROOT / 'examples' / 'cpp'}",
                     f"-Dpsom_DIR={psom.get_cmake_dir()}", *generator]
        # every target, in parallel; keep going past a failing one, so that one program's
        # error fails only the tests that run it (each of them reports it, see program())
        compile_ = [self.cmake, "--build", str(build), "--parallel", str(os.cpu_count() or 2)]
        compile_ += [arg for t in targets for arg in ("--target", t)]
        compile_ += ["--", "-k", "0"] if self.ninja else ["--", "-k"]
        with FileLock(str(build) + ".lock"):  # one build at a time (xdist workers, other runs)
            done = self._call(configure)
            if done.returncode == 0:
                done = self._call(compile_)
        return done

    def _call(self, cmd: list[str]) -> subprocess.CompletedProcess:
        # its own process group, so that stop() ends the compilers too
        if self._stopping:
            return subprocess.CompletedProcess(cmd, 1, "the session ended first", "")
        with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              start_new_session=os.name == "posix") as proc:
            self._proc = proc
            out, _ = proc.communicate()
            self._proc = None
        return subprocess.CompletedProcess(cmd, proc.returncode, out, "")

    def stop(self) -> None:
        """End a build still running (the session ends before a test needed it)."""
        self._stopping = True
        proc = self._proc
        if proc is not None and proc.poll() is None:
            if os.name == "posix":
                import signal

                os.killpg(proc.pid, signal.SIGTERM)
            else:
                proc.terminate()
        if self._thread is not None:
            self._thread.join()

    def _build_all(self) -> None:
        done = self._run()
        if done.returncode != 0:
            self._failed = done.stdout + done.stderr

    def start(self) -> None:
        """Start building every program in a background thread (once)."""
        with self._lock:
            if self._thread is None and not self.missing:
                self._thread = threading.Thread(target=self._build_all, daemon=True,
                                                name="psom-tests-cpp-build")
                self._thread.start()

    def program(self, name: str) -> Path:
        """The built program ``name`` (a target of tests/cpp/CMakeLists.txt), once the
        build is done; skips when no compiler or cmake is found, fails with the compiler's
        output when the program does not build."""
        if self.missing:
            pytest.skip("the C++ test programs need " + " and ".join(self.missing))
        self.start()
        assert self._thread is not None
        self._thread.join()
        if self._failed is not None:  # which ones? build this one alone, for its own error
            done = self._run(name)
            assert done.returncode == 0, done.stdout + done.stderr
        build = self.folder()
        exe = next((p for p in (build / name, build / "example" / name,
                                build / (name + ".exe"), build / "example" / (name + ".exe"))
                    if p.is_file()), None)
        assert exe is not None, f"{name} is not a target of tests/cpp/CMakeLists.txt"
        return exe


_CPP_BUILD = CppBuild()


@pytest.fixture(scope="session")
def cpp_build() -> CppBuild:
    """The C++ test programs, built once per session (``cpp_build.program(name)``)."""
    return _CPP_BUILD


@pytest.hookimpl(trylast=True)  # after -k / -m deselected theirs: build only what is run
def pytest_collection_modifyitems(session, config, items) -> None:
    """Modules with a test that runs a C++ program go last (whole modules, in their own
    order, so that no module fixture is set up twice), and the build starts now."""
    uses = {item.module.__name__ for item in items
            if "cpp_build" in getattr(item, "fixturenames", ()) and hasattr(item, "module")}
    if not uses or config.option.collectonly:
        return
    items.sort(key=lambda item: getattr(getattr(item, "module", None), "__name__", "") in uses)
    _CPP_BUILD.start()


def pytest_sessionfinish(session, exitstatus) -> None:
    _CPP_BUILD.stop()  # no compiler left running after the session (-x, Ctrl-C, -k)
