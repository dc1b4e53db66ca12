"""Import every module of a package (or one module) and report forbidden
modules that got loaded as a side effect.

  check_core_imports.py PACKAGE FORBIDDEN...
prints one line per module imported, then `FORBIDDEN <name>` for each
forbidden top-level module found in sys.modules; exit 0 iff none.
"""
import importlib
import pkgutil
import sys


def main():
    package, forbidden = sys.argv[1], sys.argv[2:]
    pkg = importlib.import_module(package)
    modules = [package]
    for info in pkgutil.walk_packages(getattr(pkg, '__path__', []), prefix=package + '.'):
        importlib.import_module(info.name)
        modules.append(info.name)
    for m in modules:
        print('IMPORTED', m)
    bad = sorted({name.split('.')[0] for name in sys.modules} & set(forbidden))
    for b in bad:
        print('FORBIDDEN', b)
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main())
