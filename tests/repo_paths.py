"""Paths the tests share (a plain module: conftest.py files are not importable by name once there are two)."""

from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
