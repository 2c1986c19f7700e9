# The top of the house, in rooms, one layer each (docs/DESIGN.md has the map). Each room is its
# own target and links only the rooms below it:
#   common <- agent <- media <- experiments <- cli, serve, python
# Files name a room's header by its room ("common/files.h", "media/episode_images.h"); the agent
# library's public headers are "blocks/agent/...". tests/test_house.cpp reads every #include and
# fails on one that points up a layer.
add_subdirectory(common)
add_subdirectory(agent)
add_subdirectory(media)
add_subdirectory(experiments)
add_subdirectory(serve)
add_subdirectory(cli)
add_subdirectory(python)
