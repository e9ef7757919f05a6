"""Design: survey planning (Cramer-Rao bounds) and Monte Carlo studies."""
