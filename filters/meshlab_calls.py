"""pymeshlab filters as regrid runs them: every parameter given, none left to pymeshlab's memory.

pymeshlab keeps the last value a filter parameter was explicitly given, in
this process and across MeshSets, as that parameter's default for every later
call that leaves it out (pymeshlab 2025.7: after one isotropic remeshing with
``collapseflag=False``, a remeshing that leaves the flag out collapses no
edge; ``tests/filters/test_meshlab_calls.py``). A value regrid left out would
then be whatever the user's own script last passed, and a prepared scan
would depend on what ran before it in the process. :func:`apply` passes
every parameter of :data:`PINNED` (MeshLab's own defaults, as
``pymeshlab.print_filter_parameter_list`` lists them, unless regrid sets
them) with the call's own on top.
"""

__all__ = ["PINNED", "apply"]

#: The parameters of each pymeshlab filter regrid runs, at MeshLab's defaults; a call's own values win.
#: Mesh-dependent defaults (lengths as a percentage of the bounding box) are always passed by the
#: calls themselves, so they are not listed.
PINNED = {
    "meshing_isotropic_explicit_remeshing": {
        "adaptive": False, "selectedonly": False, "featuredeg": 30.0, "checksurfdist": True, "splitflag": True,
        "collapseflag": True, "swapflag": True, "smoothflag": True, "reprojectflag": True},
    "meshing_repair_non_manifold_edges": {"method": "Remove Faces"},
    "meshing_repair_non_manifold_vertices": {"vertdispratio": 0.0},
    "meshing_remove_connected_component_by_diameter": {"removeunref": True},
    "compute_normal_for_point_clouds": {"k": 10, "smoothiter": 0, "flipflag": False},
    "generate_surface_reconstruction_ball_pivoting": {"clustering": 20.0, "creasethr": 90.0, "deletefaces": False},
    "meshing_close_holes": {"maxholesize": 30, "selected": False, "newfaceselected": True, "selfintersection": True,
                            "refinehole": False},
    "meshing_decimation_quadric_edge_collapse": {
        "targetperc": 0.0, "qualitythr": 0.3, "preserveboundary": False, "boundaryweight": 1.0,
        "preservenormal": False, "preservetopology": False, "optimalplacement": True, "planarquadric": False,
        "planarweight": 0.001, "qualityweight": False, "autoclean": True, "selected": False},
}


def apply(ms, name, **params):
    """``ms.apply_filter(name, ...)`` with every parameter of :data:`PINNED` ``[name]`` given, `params` on top."""
    return ms.apply_filter(name, **{**PINNED.get(name, {}), **params})
