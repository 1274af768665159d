"""Trade-off studies: shots whose requests conflict on purpose (`cinema check` names why),
left out of the default suite; a package, so that the files ship with the wheel."""
