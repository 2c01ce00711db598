# Godot 3 plays an exported Animation resource on a MeshInstance with our head's blend shapes
# and prints each shape's value at each time, as JSON on one line starting "WEIGHTS ".
# Paths and names come through the environment (Godot 3 takes no script arguments after --):
#   LIPSYNC_ANIM (the .tres), LIPSYNC_TARGETS (comma-separated), LIPSYNC_TIMES (comma-separated s).
extends SceneTree

func _init():
	var targets = OS.get_environment("LIPSYNC_TARGETS").split(",")
	var times = OS.get_environment("LIPSYNC_TIMES").split(",")
	var mesh = ArrayMesh.new()
	for name in targets:
		mesh.add_blend_shape(name)
	var verts = PoolVector3Array([Vector3(0, 0, 0), Vector3(1, 0, 0), Vector3(0, 1, 0)])
	var arrays = []
	arrays.resize(Mesh.ARRAY_MAX)
	arrays[Mesh.ARRAY_VERTEX] = verts
	var shapes = []
	for name in targets:
		var shape = []
		shape.resize(Mesh.ARRAY_MAX)
		shape[Mesh.ARRAY_VERTEX] = verts
		shapes.append(shape)
	mesh.add_surface_from_arrays(Mesh.PRIMITIVE_TRIANGLES, arrays, shapes)
	var root = Spatial.new()
	root.name = "root"
	var face = MeshInstance.new()
	face.name = "face"
	face.mesh = mesh
	root.add_child(face)
	var player = AnimationPlayer.new()
	root.add_child(player)
	get_root().add_child(root)
	var anim = load(OS.get_environment("LIPSYNC_ANIM"))
	if anim == null:
		print("NOT LOADED")
		quit(3)
		return
	player.add_animation("clip", anim)
	player.play("clip")
	var out = []
	for t in times:
		player.seek(float(t), true)
		var row = {}
		for name in targets:
			row[name] = face.get("blend_shapes/" + name)
		out.append(row)
	print("WEIGHTS " + to_json(out))
	quit(0)
