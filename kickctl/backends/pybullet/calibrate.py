DEMONSTRATIONS = {"stand": [], "rolling": []}
