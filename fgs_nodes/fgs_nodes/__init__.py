"""Fine-guidance system emulator for balloon-borne telescopes.

Subpackages:
  core  -- pure physics / estimation / control, no ROS imports (enforced by
           tests/test_import_layers.py and the import-linter contract)
"""
__version__ = '0.1.0'
