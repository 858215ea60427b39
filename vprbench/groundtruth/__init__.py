"""Ground truth: the matrix of true matches, its file formats and the copy each result keeps."""
