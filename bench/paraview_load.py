"""Loads a `vgl run` result's snapshots.pvd in ParaView and checks what a ParaView user expects:
every time step, the grains with their fields, the contact lines with their forces, the walls.
Run: pvpython bench/paraview_load.py RESULT_DIR   (bench/check_paraview.sh skips without pvpython)."""
import sys

from paraview import servermanager
from paraview.simple import PVDReader, UpdatePipeline

folder = sys.argv[1]
reader = PVDReader(FileName=folder + "/snapshots.pvd")
times = list(reader.TimestepValues) if hasattr(reader.TimestepValues, "__iter__") else [reader.TimestepValues]
print("time steps (axial strain):", times)
assert len(times) >= 1, "no time steps"
need_grains = {"id", "radius", "velocity", "speed", "displacement", "rotation_rate", "layer", "broken_bonds"}
def leaf(block):
    """The dataset of a part (ParaView nests each part's pieces in a block of their own)."""
    while block is not None and block.IsA("vtkMultiBlockDataSet"):
        block = block.GetBlock(0)
    return block


for t in times:
    UpdatePipeline(time=t, proxy=reader)
    data = servermanager.Fetch(reader)
    blocks = data.GetNumberOfBlocks()
    assert blocks == 3, f"expected 3 parts (grains, contacts, walls), got {blocks}"
    grains, contacts, walls = (leaf(data.GetBlock(k)) for k in range(3))
    names = {grains.GetPointData().GetArrayName(k) for k in range(grains.GetPointData().GetNumberOfArrays())}
    assert need_grains <= names, f"grain arrays missing: {need_grains - names}"
    forces = {contacts.GetCellData().GetArrayName(k) for k in range(contacts.GetCellData().GetNumberOfArrays())}
    assert {"normal_force", "shear_force"} <= forces, f"contact arrays: {forces}"
    fn = contacts.GetCellData().GetArray("normal_force").GetRange()
    print(f"t={t:.4g}: {grains.GetNumberOfPoints()} grains, {contacts.GetNumberOfCells()} contacts "
          f"(normal force {fn[0]:.3g}..{fn[1]:.3g} N), {walls.GetNumberOfCells()} wall faces")
    assert grains.GetNumberOfPoints() > 0 and walls.GetNumberOfCells() > 0
print("ParaView loads the series")
