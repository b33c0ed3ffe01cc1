"""Tests of the slotnet package."""
