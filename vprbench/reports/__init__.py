"""Reports over finished results: report, compare, inspect (figures and files)."""
