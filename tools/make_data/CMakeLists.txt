# data generator
