# loopbound CLI
