"""Benchmarks of evorl-deap: ``python -m benchmarks [--quick]`` runs the suite."""
