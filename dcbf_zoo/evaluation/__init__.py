"""Evaluation: demos, benchmarks, tables and plots."""
