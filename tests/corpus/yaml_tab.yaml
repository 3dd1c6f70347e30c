name: yaml_tab
waypoints:
	- position: [0.4, -0.25, 1.05]
