"""Common layer: parameter-spec machinery, the loop contract, exact CDR, small helpers."""
