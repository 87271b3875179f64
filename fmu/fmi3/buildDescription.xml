<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="crane">
    <SourceFileSet language="C99">
      <SourceFile name="model.c"/>
      <SourceFile name="fmi3_cs.c"/>
    </SourceFileSet>
  </BuildConfiguration>
</fmiBuildDescription>
