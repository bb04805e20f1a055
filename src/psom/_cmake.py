"""Where psom's C++ headers and CMake package are: for C++ programs that use psom.

psom ships its engine as a header-only C++17 library (``#include <psom/psom.hpp>``) with a
CMake package (``find_package(psom CONFIG)``, target ``psom::psom``); see docs/cpp.md.
Both are installed inside the Python package (``site-packages/psom/include`` and
``site-packages/psom/cmake``). An editable install imports psom from the source tree,
whose ``cpp/include`` and ``cpp/cmake`` hold the same files (the live ones), in the same
relative layout, so one relocatable ``psomConfig.cmake`` serves both.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["get_include", "get_cmake_dir"]

_PACKAGE = Path(__file__).resolve().parent


def _roots() -> list[Path]:
    """Candidate folders holding ``include/`` and ``cmake/``, the preferred first."""
    # installed wheel: site-packages/psom/{include,cmake}; a source checkout (editable
    # install, or PYTHONPATH=src): <repo>/cpp/{include,cmake} next to <repo>/src/psom
    return [_PACKAGE, _PACKAGE.parent.parent / "cpp"]


def _find(sub: str, marker: str) -> Path:
    for root in _roots():
        if (root / sub / marker).is_file():
            return root / sub
    looked = ", ".join(str(root / sub) for root in _roots())
    raise FileNotFoundError(f"psom's C++ {sub} folder was not found (looked for {marker} in "
                            f"{looked}); reinstall psom (pip install psom) to get the C++ API")


def get_include() -> str:
    """The folder to put on the C++ include path for ``#include <psom/psom.hpp>``.

    Returns
    -------
    str
        An absolute path; it contains ``psom/psom.hpp``.

    Raises
    ------
    FileNotFoundError
        If this psom was installed without its headers.

    Examples
    --------
    >>> import os, psom
    >>> os.path.isfile(os.path.join(psom.get_include(), "psom", "psom.hpp"))
    True
    """
    return str(_find("include", "psom/psom.hpp"))


def get_cmake_dir() -> str:
    """The folder of psom's CMake package, for ``-Dpsom_DIR=...`` and ``find_package(psom)``.

    Returns
    -------
    str
        An absolute path; it contains ``psomConfig.cmake``.

    Raises
    ------
    FileNotFoundError
        If this psom was installed without its CMake package.

    Examples
    --------
    >>> import os, psom
    >>> os.path.isfile(os.path.join(psom.get_cmake_dir(), "psomConfig.cmake"))
    True
    """
    return str(_find("cmake", "psomConfig.cmake"))
