"""Shared fixtures. Numeric tests run in float64 with fixed seeds."""

import pytest
import torch


@pytest.fixture(autouse=True)
def _seed() -> None:
    torch.manual_seed(0)
