"""The platforms' own result formats: Gradescope's results.json, PrairieLearn's results.json,
a Canvas grade import CSV. Each is a pure function of the batch's rows and its assignment."""
