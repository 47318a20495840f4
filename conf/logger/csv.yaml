# The same metrics as a CSV file in the run folder (metrics.csv).
backend: csv
