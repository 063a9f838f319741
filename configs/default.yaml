data: {}
model: {}
train: {}
graph: {}
sim: {}
