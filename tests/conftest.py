"""Shared fixtures: robots are loaded once per session (loading is pure and cheap to share)."""

from __future__ import annotations

import functools

import pytest

from sfsmc.model.robot import load_robot


@functools.cache
def cached_robot(name: str):
    return load_robot(name)


@pytest.fixture(scope="session")
def paper_arm():
    return cached_robot("paper_2dof")


def write(tmp_path, name: str, text: str):
    path = tmp_path / name
    path.write_text(text)
    return path
