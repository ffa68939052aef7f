"""Human3.6M positions loader (placeholder until the loader lands)."""
H36M_TRAIN_SUBJECTS = ("S1", "S5", "S6", "S7", "S8")
H36M_TEST_SUBJECTS = ("S9", "S11")
def load_h36m(path, subjects=H36M_TRAIN_SUBJECTS + H36M_TEST_SUBJECTS, **kwargs):
    raise NotImplementedError("h36m loader not written yet")
