"""What a job's raw output means: results.json and its metrics, stability, re-measurement,
frozen-state force parity.
"""
