"""Files in and out: problem files, exports, sweeps, the warm cache and the reproduction."""
