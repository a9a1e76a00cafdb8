"""The ocean's pure models (water-column geometry, seabed, currents, sonar physics): truths the world owns that vehicles also evaluate."""
