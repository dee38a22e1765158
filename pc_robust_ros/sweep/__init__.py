"""The sweep behind the paper's figure: solve specs, a resumable log, executors, the headline."""
