"""Numerical substructure (mooring models, excitation) and delay compensation by polynomial
prediction for ReaTHM testing."""
