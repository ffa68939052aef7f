"""BVH loader (placeholder until the loader lands)."""
def load_bvh(path, **kwargs):
    raise NotImplementedError("bvh loader not written yet")
def load_bvh_folder(path, **kwargs):
    raise NotImplementedError("bvh loader not written yet")
def embedded_cmu(**kwargs):
    raise NotImplementedError("bvh loader not written yet")
