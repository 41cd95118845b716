"""quadpipe: write a pipeline stage (a controller) in Python."""
